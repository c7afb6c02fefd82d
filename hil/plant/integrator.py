"""The implicit integrator: SDIRK2 substeps with a simplified Newton iteration.

The small port volumes make the plant stiff (time constants of a few microseconds), so
the implicit states are integrated with Alexander's two-stage SDIRK method (L-stable,
order 2) at a fixed substep h [s], with a simplified Newton iteration on a
finite-difference Jacobian. The factored Newton matrix I - h*GAMMA*J is formed once a
control period and kept into the next while Newton converged fast with it
(:func:`start_newton`, :func:`keep_newton`); it is refreshed whenever Newton is slow,
and a substep where Newton still fails is split adaptively (:func:`substep`). Energies
are integrated with the same quadrature as the states, so the loss breakdown closes
the energy balance.

The Newton workspace ``work`` is an (NWORK, NY) array: rows 0..NY-1 the Jacobian,
NY..2*NY-1 the factored Newton matrix, then the pivots, f(y) and a row of flags (matrix
valid, its h [s], the last period's Newton iterations, the contraction estimate eta).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.inputs import openings_between
from hil.plant.linalg import lu_factor, lu_solve
from hil.plant.pack import ISCALE0, K_NMAX, K_NTOL, SCALE0
from hil.plant.rhs import rhs

GAMMA = 1.0 - math.sqrt(2.0) / 2.0  # Alexander's SDIRK2
NWORK = 2 * L.NY + 3  # rows of the Newton workspace
_PIVOTS, _F0, _FLAGS = 2 * L.NY, 2 * L.NY + 1, 2 * L.NY + 2  # its rows after the matrices


@njit(cache=True)
def jacobian(y: np.ndarray, th: float, ub: np.ndarray, p: np.ndarray, jac: np.ndarray) -> None:
    """Forward-difference Jacobian of rhs at (y, th)."""
    n = L.NY
    yp = y.copy()
    f = np.empty(n)
    fb = np.empty(n)
    pw = np.empty(L.NPOW)
    alg = np.empty(L.NALG)
    rhs(y, th, ub, p, fb, pw, alg)
    for j in range(n):
        sc = p[SCALE0 + j]
        d = 1.5e-8 * max(abs(y[j]), 1e4 * sc)
        yp[j] = y[j] + d
        rhs(yp, th, ub, p, f, pw, alg)
        for i in range(n):
            jac[i, j] = (f[i] - fb[i]) / d
        yp[j] = y[j]


@njit(cache=True)
def newton_matrix(jac: np.ndarray, hg: float, m: np.ndarray, piv: np.ndarray) -> bool:
    """Factor the Newton matrix I - hg*jac into m, piv; False if singular."""
    n = L.NY
    for i in range(n):
        for j in range(n):
            m[i, j] = -hg * jac[i, j]
        m[i, i] += 1.0
    return lu_factor(m, piv)


@njit(cache=True)
def refresh(y: np.ndarray, hg: float, ub: np.ndarray, p: np.ndarray, jac: np.ndarray,
            m: np.ndarray, piv: np.ndarray) -> bool:
    """A fresh Jacobian at y (mid-substep inputs) and the Newton matrix I - hg*J from it."""
    jacobian(y, 0.5, ub, p, jac)
    return newton_matrix(jac, hg, m, piv)


# rows of the per-period scratch array (NSCRATCH, NPOW) an SDIRK2 step works in
_Y1, _Y2, _YB, _F1, _F2, _G, _PW1, _PW2 = range(8)
NSCRATCH = 8
_ETA = 3  # flags: the Newton contraction estimate theta/(1-theta), kept between steps


@njit(cache=True, inline="always")
def _stage(ybase: np.ndarray, yguess: np.ndarray, th: float, hg: float, ub: np.ndarray,
           p: np.ndarray, m: np.ndarray, piv: np.ndarray, f: np.ndarray, pw: np.ndarray,
           alg: np.ndarray, g: np.ndarray, flags: np.ndarray) -> int:
    """Solve Y = ybase + hg*f(Y) in place in yguess; returns iterations used, -1 on failure.

    The iteration stops when the estimated distance to the solution, eta*|dY| with
    eta = theta/(1 - theta) from the observed contraction theta, is below the tolerance
    (in units of the state scales). A stage's first correction is judged with the
    contraction of the previous stages, raised to the power 0.8 so that the estimate
    drifts up while it goes unchecked (Hairer and Wanner, RADAU5): a Newton matrix that
    contracts well settles most stages with one right-hand side evaluation.
    """
    n = L.NY
    tol = p[K_NTOL]
    maxit = int(p[K_NMAX])
    eta = max(flags[_ETA], 1e-16) ** 0.8 if flags[_ETA] > 0.0 else 1.0  # 0: none observed yet
    prev = 1e300
    for it in range(maxit):
        rhs(yguess, th, ub, p, f, pw, alg)
        for i in range(n):
            g[i] = -(yguess[i] - ybase[i] - hg * f[i])
        lu_solve(m, piv, g)
        norm = 0.0
        for i in range(n):
            yguess[i] += g[i]
            r = abs(g[i]) * p[ISCALE0 + i]
            if r > norm:
                norm = r
        if not math.isfinite(norm):
            return -1
        if it > 0:
            theta = norm / prev
            if it > 1 and theta > 0.9:
                return -1  # not contracting: the Jacobian is stale
            eta = theta / (1.0 - theta) if theta < 1.0 else 1e300
        if eta * norm <= tol or norm <= 1e-3 * tol:
            flags[_ETA] = eta
            return it + 1
        prev = norm
    return -1


@njit(cache=True, inline="always")
def sdirk_step(y: np.ndarray, h: float, ub: np.ndarray, p: np.ndarray, f0: np.ndarray,
               m: np.ndarray, piv: np.ndarray, energy: np.ndarray, alg: np.ndarray,
               scr: np.ndarray, flags: np.ndarray) -> int:
    """One SDIRK2 step of length h, in place, with the factored Newton matrix m/piv.

    On entry f0 = f(y); on success y moves to the step's end, f0 = f(y_new) (from the
    last Newton evaluation), alg holds the algebraic outputs there and ``energy`` has
    gained h*((1-g)*pw(Y1) + g*pw(Y2)); returns the Newton iterations used. On failure
    (-1) y, f0 and ``energy`` are as they were. ``scr`` is the (NSCRATCH, NPOW) scratch
    array, ``flags`` the Newton workspace's flags row.
    """
    n = L.NY
    g = GAMMA
    hg = h * g
    y1, y2, yb, f1, f2, gw = scr[_Y1], scr[_Y2], scr[_YB], scr[_F1], scr[_F2], scr[_G]
    pw1, pw2 = scr[_PW1], scr[_PW2]
    # each stage starts from a linearly implicit prediction: one Newton correction from a
    # point where f is already known (y for stage 1, the first stage for stage 2)
    for i in range(n):
        y1[i] = hg * f0[i]
    lu_solve(m, piv, y1)
    for i in range(n):
        y1[i] += y[i]
    it1 = _stage(y, y1, g, hg, ub, p, m, piv, f1, pw1, alg, gw, flags)
    if it1 <= 0:
        return -1
    for i in range(n):
        yb[i] = y[i] + h * (1.0 - g) * f1[i]
        y2[i] = h * (1.0 - g) * f1[i]
    lu_solve(m, piv, y2)
    for i in range(n):
        y2[i] += y1[i]
    it2 = _stage(yb, y2, 1.0, hg, ub, p, m, piv, f2, pw2, alg, gw, flags)
    if it2 <= 0:
        return -1
    for i in range(n):
        y[i] = y2[i]
        f0[i] = f2[i]
    for k in range(L.NPOW):
        energy[k] += h * ((1.0 - g) * pw1[k] + g * pw2[k])
    return it1 + it2


@njit(cache=True)
def _split(y: np.ndarray, h: float, ub: np.ndarray, p: np.ndarray, f0: np.ndarray,
           jac: np.ndarray, m: np.ndarray, piv: np.ndarray, energy: np.ndarray,
           alg: np.ndarray, scr: np.ndarray, flags: np.ndarray) -> int:
    """Cover a substep of length h with halved steps (down to h/2**12), the valve openings
    interpolated within it, each with a fresh Jacobian; the step grows again after a
    success. Returns Newton iterations used or -1. On return ``m`` is factored for h again.
    """
    total = 0
    ubs = ub.copy()
    pw = np.empty(L.NPOW)
    level = 1
    a = 0.0
    while a < 1.0 - 1e-12:
        frac = 0.5**level
        if a + frac > 1.0:
            frac = 1.0 - a
        b = a + frac
        openings_between(ub, a, b, ubs)
        hs = h * frac
        rhs(y, 0.0, ubs, p, f0, pw, alg)
        if not refresh(y, hs * GAMMA, ubs, p, jac, m, piv):
            return -1
        it = sdirk_step(y, hs, ubs, p, f0, m, piv, energy, alg, scr, flags)
        if it > 0:
            total += it
            a = b
            if level > 1:
                level -= 1
        else:
            level += 1
            if level > 12:
                return -1
    if not newton_matrix(jac, h * GAMMA, m, piv):
        return -1
    return total


@njit(cache=True)
def substep(y: np.ndarray, h: float, ub: np.ndarray, p: np.ndarray, f0: np.ndarray,
            jac: np.ndarray, m: np.ndarray, piv: np.ndarray, energy: np.ndarray,
            alg: np.ndarray, fresh: bool, scr: np.ndarray, flags: np.ndarray) -> int:
    """One substep of length h, in place: an SDIRK2 step, retried once with a fresh
    Jacobian when Newton fails on a kept one (``fresh`` False), else split adaptively.

    A pressure shock (a valve opening onto a loaded chamber, a check valve cracking) can
    defeat Newton at the nominal substep; the interval is then covered by halved steps.
    Returns Newton iterations used or -1. On return ``m`` is factored for h.
    """
    it = sdirk_step(y, h, ub, p, f0, m, piv, energy, alg, scr, flags)
    if it > 0:
        return it
    if not fresh and refresh(y, h * GAMMA, ub, p, jac, m, piv):
        it = sdirk_step(y, h, ub, p, f0, m, piv, energy, alg, scr, flags)
        if it > 0:
            return it
    return _split(y, h, ub, p, f0, jac, m, piv, energy, alg, scr, flags)


@njit(cache=True)
def start_newton(y: np.ndarray, h: float, ub: np.ndarray, p: np.ndarray, work: np.ndarray,
                 piv: np.ndarray, alg: np.ndarray, budget: float) -> int:
    """f(y) and the Newton matrix for a period's first substep of length h, in ``work``.

    Last period's matrix is kept if it was formed for the same h and Newton needed at
    most ``budget`` iterations with it; else a fresh one is formed. Returns 1 (fresh),
    0 (kept) or -1 (singular). f(y) is evaluated only in a plant's first period: after
    that the f row holds f at the end of the last step (from its last Newton
    evaluation, under last slot's inputs), which only the stage predictions use, as
    they do at every slot boundary within a period.
    """
    n = L.NY
    flags = work[_FLAGS]
    if flags[0] != 1.0:
        pw = np.empty(L.NPOW)
        rhs(y, 0.0, ub, p, work[_F0], pw, alg)
    if flags[0] != 1.0 or flags[1] != h or flags[2] > budget:
        return 1 if refresh(y, h * GAMMA, ub, p, work[0:n], work[n : 2 * n], piv) else -1
    for i in range(n):
        piv[i] = int(work[_PIVOTS, i])
    return 0


@njit(cache=True, inline="always")
def newton_rows(work: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(jac, m, f0, flags): the Jacobian, the factored Newton matrix, the f(y) row and the
    flags row of ``work``."""
    n = L.NY
    return work[0:n], work[n : 2 * n], work[_F0], work[_FLAGS]


@njit(cache=True, inline="always")
def keep_newton(work: np.ndarray, piv: np.ndarray, h: float, iters: int) -> None:
    """Keep the Newton matrix in ``work`` for the next period: its pivots, its h [s] and
    the Newton iterations this period needed."""
    for i in range(L.NY):
        work[_PIVOTS, i] = piv[i]
    flags = work[_FLAGS]
    flags[0] = 1.0
    flags[1] = h
    flags[2] = iters
