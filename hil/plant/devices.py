"""The drive firmware in the plant: command latching, timeouts, faults and the device slots.

At the start of a control period :func:`begin_period` latches the command into the held
slots of the auxiliary state, applies the command timeout, the valve driver's latency and
injected faults, and fills the period's device set-points ``dev`` (``D_*``: speed request
[rad/s], enable, torque limit [N*m], coil currents [A], Diff valve states, rig force
[N]). Once a device slot :func:`devices` runs the inverter (speed loop, current loop),
the valve driver with its coils and spools, and the rig's force controller, and hands the
right-hand side its inputs over the slot (:mod:`hil.plant.inputs`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from firmware_model.inverter import inverter_torque
from firmware_model.valve_driver import lh_spool, switching_valve
from hil.plant import inputs as U
from hil.plant.inputs import lerp
from hil.plant.pack import (
    K_ICR,
    K_IFULL,
    K_IMAX,
    K_KI,
    K_KP,
    K_MODE,
    K_NSLOT,
    K_PMAX,
    K_TCOIL,
    K_TIMEOUT,
    K_TLH,
    K_TPEAK,
    K_TSW,
    K_TTAU,
    K_VDEAD,
    K_WLAG,
    K_WMAX,
)
from hil.plant.rig_control import rig_force_control

#: conductance of the injected low-pressure-circuit leak (FAULT_LP_LEAK) [m^3/(s*Pa)]
LP_LEAK = 1e-9

# extra slots after the auxiliary state: held command of the drives
HELD0 = L.NAUX
NAUX_TOTAL = L.NAUX + L.NC

# device set-points latched at the start of a period (see begin_period)
D_WREF, D_ENABLE, D_TLIM, D_ILHP, D_ILHR, D_DP, D_DR, D_FSET = range(8)
# and the firmware's first-order decays over one slot, exp(-slot/tau) [-]: speed-request
# filter, torque (current loop), LH coil, LH spool (constant within a period)
D_DECAY_W, D_DECAY_T, D_DECAY_COIL, D_DECAY_SPOOL = range(8, 12)
ND = 12

NDELAY = 128  # periods the valve-command delay line holds
DELAY0 = NAUX_TOTAL  # four rings of NDELAY after the held command
NAUX_ALL = DELAY0 + 4 * NDELAY


@njit(cache=True)
def _delay_valves(aux: np.ndarray, dev: np.ndarray, nd: int) -> None:
    """Valve driver latency: the valves act on the command of ``nd`` periods ago."""
    if nd >= NDELAY:
        nd = NDELAY - 1
    w = int(aux[L.DELAY_IDX])
    r = (w - nd) % NDELAY
    for q, d in enumerate((D_ILHP, D_ILHR, D_DP, D_DR)):
        aux[DELAY0 + q * NDELAY + w] = dev[d]
        dev[d] = aux[DELAY0 + q * NDELAY + r]
    aux[L.DELAY_IDX] = (w + 1) % NDELAY


@njit(cache=True)
def begin_period(aux: np.ndarray, cmd: np.ndarray, y: np.ndarray, p: np.ndarray,
                 period: float, dev: np.ndarray) -> None:
    """Drive firmware at the start of a period: latch a fresh command, apply timeouts.

    A period without a valid command keeps the last one; after the command
    timeout the inverter brings the motor to zero speed and then disables, and
    the valve driver de-energises every valve (the LH valves close and hold).
    """
    if cmd[L.C_VALID] > 0.5:
        aux[L.CMD_AGE] = 0.0
        for k in (L.C_SPEED, L.C_ENABLE, L.C_TORQUE_LIMIT):
            aux[HELD0 + k] = cmd[k]
    else:
        aux[L.CMD_AGE] += period
    if cmd[L.C_VALID_VALVES] > 0.5:
        aux[L.CMD_AGE_VALVES] = 0.0
        for k in (L.C_I_LHP, L.C_I_LHR, L.C_DIFF_PIST, L.C_DIFF_ROD):
            aux[HELD0 + k] = cmd[k]
    else:
        aux[L.CMD_AGE_VALVES] += period
    dev[D_WREF] = aux[HELD0 + L.C_SPEED]
    dev[D_ENABLE] = aux[HELD0 + L.C_ENABLE]
    dev[D_TLIM] = aux[HELD0 + L.C_TORQUE_LIMIT]
    dev[D_ILHP] = aux[HELD0 + L.C_I_LHP]
    dev[D_ILHR] = aux[HELD0 + L.C_I_LHR]
    dev[D_DP] = aux[HELD0 + L.C_DIFF_PIST]
    dev[D_DR] = aux[HELD0 + L.C_DIFF_ROD]
    if aux[L.CMD_AGE] > p[K_TIMEOUT]:
        dev[D_WREF] = 0.0
        if abs(y[L.OMEGA]) < 5.0:
            dev[D_ENABLE] = 0.0
    if aux[L.CMD_AGE_VALVES] > p[K_TIMEOUT]:
        dev[D_ILHP] = 0.0
        dev[D_ILHR] = 0.0
        dev[D_DP] = 0.0
        dev[D_DR] = 0.0
        aux[HELD0 + L.C_DIFF_PIST] = 0.0
        aux[HELD0 + L.C_DIFF_ROD] = 0.0
    if p[K_VDEAD] > 0.0:
        _delay_valves(aux, dev, int(p[K_VDEAD] / period + 0.5))
    fault = int(cmd[L.C_FAULT])
    aux[HELD0 + L.C_FAULT] = cmd[L.C_FAULT]
    if fault & L.FAULT_INVERTER:
        dev[D_ENABLE] = 0.0
    if fault & L.FAULT_LHP_OPEN:
        dev[D_ILHP] = 0.0
    if fault & L.FAULT_LHR_OPEN:
        dev[D_ILHR] = 0.0
    if fault & L.FAULT_DP_OPEN:
        dev[D_DP] = 0.0
        aux[HELD0 + L.C_DIFF_PIST] = 0.0
    if fault & L.FAULT_DR_OPEN:
        dev[D_DR] = 0.0
        aux[HELD0 + L.C_DIFF_ROD] = 0.0
    dev[D_FSET] = cmd[L.C_FORCE]  # the rig's own set-point, not a drive command
    hs = period / p[K_NSLOT]
    dev[D_DECAY_W] = math.exp(-hs / p[K_WLAG]) if p[K_WLAG] > 0.0 else 0.0
    dev[D_DECAY_T] = math.exp(-hs / p[K_TTAU]) if p[K_TTAU] > 0.0 else 0.0
    replay = p[K_MODE] > 0.5 and p[K_MODE] < 1.5  # measured currents drive the spools
    dev[D_DECAY_COIL] = math.exp(-hs / (1e-6 if replay else p[K_TCOIL]))
    dev[D_DECAY_SPOOL] = math.exp(-hs / p[K_TLH])
    if p[K_MODE] > 1.5:
        # drives: the drives run from their commands; the force is the measured one
        aux[L.REPLAY_SLOT] = 0.0
    elif p[K_MODE] > 0.5:
        # replay: inputs are measurements, always applied; keep last period's for interpolation
        aux[L.CMD_AGE] = 0.0
        aux[L.CMD_AGE_VALVES] = 0.0
        dev[D_WREF] = cmd[L.C_SPEED]
        dev[D_ILHP] = cmd[L.C_I_LHP]
        dev[D_ILHR] = cmd[L.C_I_LHR]
        dev[D_DP] = cmd[L.C_DIFF_PIST]
        dev[D_DR] = cmd[L.C_DIFF_ROD]
        aux[L.REPLAY_SLOT] = 0.0


@njit(cache=True)
def end_period(aux: np.ndarray, dev: np.ndarray) -> None:
    """After a period's slots: its measured inputs become the previous samples that the
    replay interpolates from in the next period."""
    aux[L.REPLAY_W_PREV] = dev[D_WREF]
    aux[L.REPLAY_F_PREV] = dev[D_FSET]
    aux[L.REPLAY_ILHP_PREV] = dev[D_ILHP]
    aux[L.REPLAY_ILHR_PREV] = dev[D_ILHR]


@njit(cache=True, inline="always")
def _over_slot(prev: float, now: float, a: float, b: float) -> tuple[float, float]:
    """A measured input at the slot's start and end, the fractions a and b of the period,
    interpolated linearly from last period's sample ``prev`` to this one's, ``now``."""
    return lerp(prev, now, a), lerp(prev, now, b)


@njit(cache=True)
def devices(aux: np.ndarray, y: np.ndarray, dev: np.ndarray, p: np.ndarray, hs: float,
            alg: np.ndarray, ub: np.ndarray) -> None:
    """One device slot of length hs: inverter, valve driver and spools, rig controller.

    Fills ``ub`` with the inputs the implicit states see over the slot. In replay mode
    the measured coil currents drive the spools directly; they, speed and load-cell force
    are interpolated linearly over the period from the previous sample to this one (each
    sample is the signal at the period's end: held over the period, it would act half a
    period early). (One function: a call per slot to a helper would cost more than the
    slot's arithmetic.)
    """
    replay = p[K_MODE] > 0.5 and p[K_MODE] < 1.5
    drives = p[K_MODE] > 1.5
    a = aux[L.REPLAY_SLOT]  # the slot's start and end, as fractions of the period
    b = a + 1.0 / p[K_NSLOT]
    i_setp, i_setr = dev[D_ILHP], dev[D_ILHR]
    if replay:  # the measured currents at the slot's start and end, as speed and force
        i_lhp, i_setp = _over_slot(aux[L.REPLAY_ILHP_PREV], i_setp, a, b)
        i_lhr, i_setr = _over_slot(aux[L.REPLAY_ILHR_PREV], i_setr, a, b)
    else:  # the inverter: speed-request filter, speed loop, current loop as a lag
        enable = dev[D_ENABLE] > 0.5
        w_ref = dev[D_WREF]
        if p[K_WLAG] > 0.0:
            aux[L.W_FILT] = w_ref + (aux[L.W_FILT] - w_ref) * dev[D_DECAY_W]
            w_ref = aux[L.W_FILT]
        t_ref, aux[L.T_INT] = inverter_torque(aux[L.T_INT], w_ref, y[L.OMEGA], enable,
                                              dev[D_TLIM], p[K_KP], p[K_KI], p[K_TPEAK],
                                              p[K_PMAX], p[K_WMAX], hs)
        tm = aux[L.T_MOTOR]
        aux[L.T_MOTOR] = t_ref + (tm - t_ref) * dev[D_DECAY_T] if p[K_TTAU] > 0.0 else t_ref
        aux[L.EN] = 1.0 if enable else 0.0
        i_lhp, i_lhr = aux[L.I_LHP], aux[L.I_LHR]
    # the valve driver: coils and spools of the LH valves, the switching Diff valves
    ub[U.LHP0] = aux[L.S_LHP]
    ub[U.LHR0] = aux[L.S_LHR]
    ub[U.DP0] = aux[L.S_DP]
    ub[U.DR0] = aux[L.S_DR]
    dc, ds = dev[D_DECAY_COIL], dev[D_DECAY_SPOOL]
    aux[L.I_LHP], aux[L.S_LHP] = lh_spool(i_setp, i_lhp, aux[L.S_LHP], dc, ds,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX])
    aux[L.I_LHR], aux[L.S_LHR] = lh_spool(i_setr, i_lhr, aux[L.S_LHR], dc, ds,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX])
    aux[L.S_DP] = switching_valve(dev[D_DP], aux[L.S_DP], hs, p[K_TSW])
    aux[L.S_DR] = switching_valve(dev[D_DR], aux[L.S_DR], hs, p[K_TSW])
    ub[U.LHP1] = aux[L.S_LHP]
    ub[U.LHR1] = aux[L.S_LHR]
    ub[U.DP1] = aux[L.S_DP]
    ub[U.DR1] = aux[L.S_DR]
    if replay or drives:  # the measured load-cell force replaces the load rig
        ub[U.F0], ub[U.F1] = _over_slot(aux[L.REPLAY_F_PREV], dev[D_FSET], a, b)
        aux[L.REPLAY_SLOT] = b
    if replay:  # the measured speed, its slope fed forward; the torque is implied
        w_prev, w_now = aux[L.REPLAY_W_PREV], dev[D_WREF]
        ub[U.W0], ub[U.W1] = _over_slot(w_prev, w_now, a, b)
        ub[U.DW] = (w_now - w_prev) / (hs * p[K_NSLOT])
        ub[U.TM] = 0.0
        ub[U.USV] = 0.0
        ub[U.EN] = 1.0
        ub[U.LPLEAK] = 0.0
        aux[L.EN] = 1.0
        return
    ub[U.TM] = aux[L.T_MOTOR]
    ub[U.EN] = aux[L.EN]
    ub[U.LPLEAK] = LP_LEAK if int(aux[HELD0 + L.C_FAULT]) & L.FAULT_LP_LEAK else 0.0
    ub[U.DW] = 0.0
    if drives:  # the load rig's servovalve and controller are not simulated
        ub[U.W0] = 0.0
        ub[U.W1] = 0.0
        ub[U.USV] = 0.0
    else:
        ub[U.USV] = rig_force_control(aux, dev[D_FSET], alg, y, p, hs)
    aux[L.U_SV] = ub[U.USV]
