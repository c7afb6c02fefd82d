"""The control period: one period under a held command, and a whole command profile.

A period of ``period`` [s] is split into ``NSLOT`` device slots: the drive firmware
(speed loop, valve driver) and the rig's force controller update once a slot, as digital
controllers at NSLOT/period Hz (:mod:`hil.plant.devices`), and write their outputs into
the period's input table (:mod:`hil.plant.inputs`). The implicit states take ``NSTEP``
SDIRK2 steps a period (:mod:`hil.plant.integrator`), independent of the slots: a slot that
starts where a step starts samples the plant's state there; one that starts within a step
samples it as predicted from the step's start (the motor speed integrated under the
slots' motor torques against the pump torque there, the load-cell force extrapolated
from the last step). The sensors are sampled at the end of the period
(:mod:`hil.plant.sensors`). Everything here is pure numeric code on flat arrays (slot
layout :mod:`firmware_model.slots`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.devices import (
    D_FSET,
    D_WREF,
    DEV0,
    F_STEP,
    H_STEP,
    ND,
    UB0,
    begin_period,
    devices,
    period_inputs,
)
from hil.plant.inputs import NU, TM0
from hil.plant.integrator import (
    GAMMA,
    keep_newton,
    newton_rows,
    refresh,
    scratch,
    step,
    work_flags,
)
from hil.plant.pack import K_J, K_JREUSE, K_NSLOT, K_NSTEP
from hil.plant.rhs import pump_torque
from hil.plant.sensors import measure
from hil.plant.state import pressures


@njit(cache=True, error_model="numpy")
def _predicted_speed(w_a: float, t_pump: float, a: float, t: float, nslot: int,
                     ub: np.ndarray, period: float, inertia: float) -> float:
    """Motor speed [rad/s] at the fraction t of the period, from w_a at a: the slots'
    motor torques in the table against the pump torque t_pump [N*m] held from a."""
    w = w_a
    k = int(a * nslot)
    while k < nslot and k / nslot < t:
        lo = max(a, k / nslot)
        hi = min(t, (k + 1) / nslot)
        if hi > lo:
            w += (hi - lo) * period * (ub[TM0 + k] - t_pump) / inertia
        k += 1
    return w


@njit(cache=True, error_model="numpy")
def advance(
    y: np.ndarray,
    aux: np.ndarray,
    energy: np.ndarray,
    cmd: np.ndarray,
    p: np.ndarray,
    period: float,
    rng: np.ndarray,
    meas: np.ndarray,
    alg: np.ndarray,
    work: np.ndarray,
) -> int:
    """Advance the plant one control period under zero-order-hold ``cmd``.

    The device firmware runs once a slot (``NSLOT`` a period), the implicit states take
    ``NSTEP`` SDIRK2 steps (see the module doc). ``work`` is a (NWORK, NY) scratch
    array that keeps the Newton matrix between steps and calls.
    Returns the Newton iterations used, or -1 if the integrator failed (or left a state
    that is not finite).
    """
    nslot = int(p[K_NSLOT])
    nstep = int(p[K_NSTEP])
    hs = period / nslot
    h = period / nstep
    budget = p[K_JREUSE]  # Newton iterations a kept matrix may need in a step
    dev = aux[DEV0 : DEV0 + ND]
    begin_period(aux, cmd, y, p, period, dev)
    ub = aux[UB0 : UB0 + NU]
    period_inputs(aux, dev, p, period, ub)
    jac, m, piv, f0 = newton_rows(work)
    flags = work_flags(work)
    st = scratch()
    iters = 0
    pressures(y, p, alg)
    f_a = aux[L.F_LC]
    for s in range(nstep):
        a = s / nstep
        b = (s + 1) / nstep
        # slots starting in [a, b): the first one may start exactly at a
        j0 = (s * nslot + nstep - 1) // nstep
        j1 = ((s + 1) * nslot + nstep - 1) // nstep
        if s > 0:
            f_a = alg[L.A_F_LC]
        j = j0
        if j < j1 and j * nstep == s * nslot:
            devices(aux, dev, p, hs, j, y[L.OMEGA], f_a, alg[L.A_P_L1], ub)
            j += 1
        if j < j1:  # slots within the step: the state predicted from its start
            df = 0.0
            if aux[H_STEP] > 0.0:
                df = (f_a - aux[F_STEP]) / aux[H_STEP]
            t_pump = pump_torque(y[L.OMEGA], alg[L.A_P_A] - alg[L.A_P_B], p)[0]
            p_l1 = alg[L.A_P_L1]
            while j < j1:
                t = j / nslot
                w = _predicted_speed(y[L.OMEGA], t_pump, a, t, nslot, ub, period, p[K_J])
                devices(aux, dev, p, hs, j, w, f_a + (t - a) * period * df, p_l1, ub)
                j += 1
        aux[F_STEP] = f_a
        aux[H_STEP] = h
        fresh = False
        if flags[0] != 1.0 or flags[1] != h or flags[2] > budget:
            if not refresh(y, 0.5 * (a + b), h * GAMMA, ub, p, jac, m, piv, flags):
                return -1
            fresh = True
        it = step(y, a, b, period, ub, p, f0, jac, m, piv, energy, alg, fresh, flags, st)
        if it < 0:
            return -1
        keep_newton(work, h, it)
        iters += it
    for i in range(L.NY):
        if not np.isfinite(y[i]):
            return -1
    aux[L.TIME] += period
    aux[L.F_LC] = alg[L.A_F_LC]
    aux[L.REPLAY_W_PREV] = dev[D_WREF]
    aux[L.REPLAY_F_PREV] = dev[D_FSET]
    pressures(y, p, alg)
    measure(y, aux, alg, p, rng, meas)
    return iters


@njit(cache=True, error_model="numpy")
def run_profile(
    y: np.ndarray,
    aux: np.ndarray,
    energy: np.ndarray,
    cmds: np.ndarray,
    p: np.ndarray,
    period: float,
    rng: np.ndarray,
    meas_out: np.ndarray,
    alg_out: np.ndarray,
    y_out: np.ndarray,
    aux_out: np.ndarray,
    work: np.ndarray,
) -> int:
    """Run a whole open-loop command profile (rows of ``cmds``), recording every period.

    Returns the number of periods done; fewer than ``len(cmds)`` means failure there.
    """
    meas = np.empty(L.NM)
    alg = np.empty(L.NALG)
    for k in range(cmds.shape[0]):
        it = advance(y, aux, energy, cmds[k], p, period, rng, meas, alg, work)
        if it < 0:
            return k
        meas_out[k] = meas
        alg_out[k] = alg
        y_out[k] = y
        aux_out[k] = aux[: aux_out.shape[1]]
    return cmds.shape[0]
