"""The implicit integrator: SDIRK2 steps with a simplified Newton iteration.

The small port volumes make the plant stiff (time constants of a few microseconds), so
the implicit states are integrated with Alexander's two-stage SDIRK method (L-stable,
order 2) at a fixed step, with a simplified Newton iteration on the analytic Jacobian
(:mod:`hil.plant.jacobian`). A step covers the part [a, b] of the control period (as
fractions of it); the right-hand side reads the period's input table there. The factored
Newton matrix I - h*GAMMA*J is kept from step to step, and from period to period, while
Newton converged fast with it (:func:`keep_newton`); it is refreshed when Newton is slow
or fails, and a step where Newton still fails is split adaptively (:func:`step`).
Energies are integrated with the same quadrature as the states, so the loss breakdown
closes the energy balance.

The Newton workspace ``work`` is an (NWORK, NY) array: rows 0..NY-1 the Jacobian,
NY..2*NY-1 the factored Newton matrix, then the pivots, f(y) and the flags (matrix
valid, its h [s], the Newton iterations of the last step; then running counts of Jacobian
refreshes, split steps and steps, for profiling; the last converged Newton rate eta).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.jacobian import jacobian
from hil.plant.linalg import lu_factor, lu_solve
from hil.plant.pack import K_NMAX, K_NTOL, SCALE0
from hil.plant.rhs import rhs

GAMMA = 1.0 - math.sqrt(2.0) / 2.0  # Alexander's SDIRK2
NWORK = 2 * L.NY + 3  # rows of the Newton workspace
_PIVOTS, _F0, _FLAGS = 2 * L.NY, 2 * L.NY + 1, 2 * L.NY + 2  # its rows after the matrices
N_REFRESH, N_SPLIT, N_STEP = 3, 4, 5  # the counters in the flags row
ETA = 6  # flags: theta/(1 - theta) of the last Newton iteration that converged
MAX_SPLIT = 12  # a failing step is covered by steps down to 2**-MAX_SPLIT of it


@njit(cache=True, error_model="numpy")
def newton_matrix(jac: np.ndarray, hg: float, m: np.ndarray, piv: np.ndarray) -> bool:
    """Factor the Newton matrix I - hg*jac into m, piv; False if singular."""
    n = L.NY
    for i in range(n):
        for j in range(n):
            m[i, j] = -hg * jac[i, j]
        m[i, i] += 1.0
    return lu_factor(m, piv)


@njit(cache=True, error_model="numpy")
def refresh(y: np.ndarray, th: float, hg: float, ub: np.ndarray, p: np.ndarray,
            jac: np.ndarray, m: np.ndarray, piv: np.ndarray, flags: np.ndarray) -> bool:
    """The Jacobian at (y, th) and the Newton matrix I - hg*J from it (counted in
    ``flags``)."""
    flags[N_REFRESH] += 1.0
    jacobian(y, th, ub, p, jac)
    return newton_matrix(jac, hg, m, piv)


@njit(cache=True, error_model="numpy")
def _stage(ybase: np.ndarray, yguess: np.ndarray, th: float, hg: float, ub: np.ndarray,
           p: np.ndarray, m: np.ndarray, piv: np.ndarray, f: np.ndarray, pw: np.ndarray,
           alg: np.ndarray, g: np.ndarray, flags: np.ndarray) -> int:
    """Solve Y = ybase + hg*f(Y) in place in yguess; returns iterations used, -1 on failure.

    The iteration stops when the error left in Y, estimated as eta times the last
    correction, is within the tolerance (Hairer and Wanner's criterion): eta =
    theta/(1 - theta) with theta the contraction rate of the corrections, before a second
    correction the last converged stage's eta (in ``flags``) to the power 0.8. On success
    f = (Y - ybase)/hg, the stage derivative the converged Y implies (it conserves oil as
    Y does); pw and alg are those of the last evaluation.
    """
    n = L.NY
    tol = p[K_NTOL]
    maxit = int(p[K_NMAX])
    prev = 1e300
    eta = flags[ETA]
    eta = max(eta, 1e-4) ** 0.8 if eta > 0.0 else 1.0
    for it in range(maxit):
        rhs(yguess, th, ub, p, f, pw, alg)
        for i in range(n):
            g[i] = -(yguess[i] - ybase[i] - hg * f[i])
        lu_solve(m, piv, g)
        norm = 0.0
        for i in range(n):
            yguess[i] += g[i]
            r = abs(g[i]) / p[SCALE0 + i]
            if r > norm:
                norm = r
        if not math.isfinite(norm):
            return -1
        if it > 0:
            theta = norm / prev
            eta = theta / (1.0 - theta) if theta < 1.0 else 1e300
        if eta * norm <= tol:
            if it > 0:
                flags[ETA] = eta
            for i in range(n):
                f[i] = (yguess[i] - ybase[i]) / hg
            return it + 1
        if it > 1 and norm > 0.9 * prev:
            return -1  # not contracting: the Jacobian is stale
        prev = norm
    return -1


@njit(cache=True, error_model="numpy")
def sdirk_step(y: np.ndarray, a: float, b: float, period: float, ub: np.ndarray,
               p: np.ndarray, f0: np.ndarray, m: np.ndarray, piv: np.ndarray,
               energy: np.ndarray, alg: np.ndarray, st: np.ndarray,
               flags: np.ndarray) -> int:
    """One SDIRK2 step over the part [a, b] of the period, in place, with the factored
    Newton matrix m/piv (formed for h = (b - a)*period); ``st`` is scratch space
    (:func:`scratch`).

    On entry f0 = f(y); on success y moves to the step's end, f0 = f(y_new), alg holds
    the algebraic outputs there and ``energy`` has gained h*((1-g)*pw(Y1) + g*pw(Y2));
    returns the Newton iterations used. On failure (-1) y, f0 and ``energy`` are as
    they were.
    """
    n = L.NY
    g = GAMMA
    h = (b - a) * period
    hg = h * g
    y1, y2, yb, f1, f2, gn = st[0, :n], st[1, :n], st[2, :n], st[3, :n], st[4, :n], st[5, :n]
    pw1, pw2 = st[6], st[7]
    for i in range(n):
        y1[i] = y[i] + hg * f0[i]
    it1 = _stage(y, y1, a + g * (b - a), hg, ub, p, m, piv, f1, pw1, alg, gn, flags)
    if it1 <= 0:
        return -1
    for i in range(n):
        yb[i] = y[i] + h * (1.0 - g) * f1[i]
        y2[i] = y[i] + h * f1[i]
    it2 = _stage(yb, y2, b, hg, ub, p, m, piv, f2, pw2, alg, gn, flags)
    if it2 <= 0:
        return -1
    for i in range(n):
        y[i] = y2[i]
        f0[i] = f2[i]
    for k in range(L.NPOW):
        energy[k] += h * ((1.0 - g) * pw1[k] + g * pw2[k])
    return it1 + it2


@njit(cache=True, error_model="numpy")
def _split(y: np.ndarray, a: float, b: float, period: float, ub: np.ndarray, p: np.ndarray,
           f0: np.ndarray, jac: np.ndarray, m: np.ndarray, piv: np.ndarray,
           energy: np.ndarray, alg: np.ndarray, flags: np.ndarray, st: np.ndarray) -> int:
    """Cover [a, b] with halved steps (down to 2**-MAX_SPLIT of it), each with a fresh
    Jacobian; the step grows again after a success. Returns Newton iterations used or -1.
    On return ``m`` is factored for the whole step (b - a)*period again.
    """
    flags[N_SPLIT] += 1.0
    total = 0
    pw = st[8]
    level = 1
    u = 0.0
    while u < 1.0 - 1e-12:
        frac = 0.5**level
        if u + frac > 1.0:
            frac = 1.0 - u
        c = a + u * (b - a)
        d = a + (u + frac) * (b - a)
        hs = (d - c) * period
        rhs(y, c, ub, p, f0, pw, alg)
        if not refresh(y, 0.5 * (c + d), hs * GAMMA, ub, p, jac, m, piv, flags):
            return -1
        it = sdirk_step(y, c, d, period, ub, p, f0, m, piv, energy, alg, st, flags)
        if it > 0:
            total += it
            u += frac
            if level > 1:
                level -= 1
        else:
            level += 1
            if level > MAX_SPLIT:
                return -1
    if not newton_matrix(jac, (b - a) * period * GAMMA, m, piv):
        return -1
    return total


@njit(cache=True, error_model="numpy")
def step(y: np.ndarray, a: float, b: float, period: float, ub: np.ndarray, p: np.ndarray,
         f0: np.ndarray, jac: np.ndarray, m: np.ndarray, piv: np.ndarray,
         energy: np.ndarray, alg: np.ndarray, fresh: bool, flags: np.ndarray,
         st: np.ndarray) -> int:
    """One step over [a, b] of the period, in place: an SDIRK2 step, retried once with a
    fresh Jacobian when Newton fails on a kept one (``fresh`` False), else split.

    A pressure shock (a valve opening onto a loaded chamber, a check valve cracking) can
    defeat Newton at the nominal step; the interval is then covered by halved steps.
    Returns Newton iterations used or -1. On return ``m`` is factored for the step.
    """
    flags[N_STEP] += 1.0
    it = sdirk_step(y, a, b, period, ub, p, f0, m, piv, energy, alg, st, flags)
    if it > 0:
        return it
    h = (b - a) * period
    if not fresh and refresh(y, 0.5 * (a + b), h * GAMMA, ub, p, jac, m, piv, flags):
        it = sdirk_step(y, a, b, period, ub, p, f0, m, piv, energy, alg, st, flags)
        if it > 0:
            return it
    return _split(y, a, b, period, ub, p, f0, jac, m, piv, energy, alg, flags, st)


@njit(cache=True, inline="always", error_model="numpy")
def work_flags(work: np.ndarray) -> np.ndarray:
    """The flags row of ``work``: matrix valid (1), its h [s], the last step's iterations."""
    return work[_FLAGS]


NSCRATCH = 9  # rows of the step's scratch space


@njit(cache=True, inline="always", error_model="numpy")
def scratch() -> np.ndarray:
    """Scratch space of a step: the stages, their derivatives, the Newton correction and
    the stages' powers (one allocation a period instead of several a step)."""
    return np.empty((NSCRATCH, max(L.NY, L.NPOW)))


@njit(cache=True, inline="always", error_model="numpy")
def newton_rows(work: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(jac, m, piv, f0): the Jacobian, the factored Newton matrix, its pivots (as floats)
    and the f(y) row of ``work``."""
    n = L.NY
    return work[0:n], work[n : 2 * n], work[_PIVOTS], work[_F0]


@njit(cache=True, inline="always", error_model="numpy")
def keep_newton(work: np.ndarray, h: float, iters: int) -> None:
    """Keep the Newton matrix in ``work`` for the next step: its h [s] and the Newton
    iterations the last step needed."""
    flags = work[_FLAGS]
    flags[0] = 1.0
    flags[1] = h
    flags[2] = iters
