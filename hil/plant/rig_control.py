"""The HiL load rig's force controller, a digital controller run once a device slot.

PID on the measured load-cell force [N] with a filtered derivative and conditional
integration, plus a feed-forward of the servovalve opening [-] from the EHA velocity
[m/s] the rig predicts from pump speed and valve states. Its state lives in the
auxiliary slots ``FC_INT``, ``FC_EPREV`` and ``FC_DF``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.pack import (
    K_AA,
    K_ALP,
    K_AP,
    K_DISP,
    K_FFF,
    K_FKD,
    K_FKI,
    K_FKP,
    K_FTAU,
    K_KSV,
    K_PS,
    K_PT,
)


@njit(cache=True)
def rig_force_control(aux: np.ndarray, f_set: float, alg: np.ndarray, y: np.ndarray,
                      p: np.ndarray, h: float) -> float:
    """HiL force controller: PID on the load-cell force + feed-forward of the servovalve
    opening from the EHA velocity PREDICTED from pump speed and valve states.

    One step of length h [s] towards the set-point f_set [N]; returns the servovalve
    command [-], limited to [-1, 1].
    """
    # predicted EHA velocity: pump flow over the area the pump flow acts on
    q = p[K_DISP] * y[L.OMEGA]
    # The prediction scales with the more open LH valve: closed valves mean valve control
    # (standstill). It ignores that a throttled outflow valve still passes the pump flow, a
    # known imperfection of the rig's predictor (as on the real rig: paper 002, Sec. 3.1).
    lh_open = max(aux[L.S_LHP], aux[L.S_LHR])
    # The Diff valve openings blend the area the pump flow acts on: open to the rod side,
    # the piston area; open to the piston side, the annulus; both shut (mid-swap: the
    # pump moves oil between two closed chambers), the mean of the two. Only the
    # openings are known to the rig, not the flows: the prediction stays imperfect.
    s_r = aux[L.S_DR]
    s_p = aux[L.S_DP]
    shut = max(0.0, 1.0 - s_r - s_p)
    inv_area = (s_r / p[K_AP] + s_p / p[K_AA] + shut * 2.0 / (p[K_AP] + p[K_AA])) \
        / max(1.0, s_r + s_p)
    v_pred = q * inv_area * min(1.0, lh_open / 0.2)
    p1 = alg[L.A_P_L1]
    if v_pred >= 0.0:
        dpl = max(p[K_PS] - p1, 1e5)
    else:
        dpl = max(p1 - p[K_PT], 1e5)
    u_ff = p[K_FFF] * p[K_ALP] * v_pred / (p[K_KSV] * math.sqrt(dpl))
    e = f_set - aux[L.F_LC]
    a = h / (p[K_FTAU] + h)
    aux[L.FC_DF] += a * ((e - aux[L.FC_EPREV]) / h - aux[L.FC_DF])
    aux[L.FC_EPREV] = e
    u = u_ff + p[K_FKP] * e + aux[L.FC_INT] + p[K_FKD] * aux[L.FC_DF]
    # conditional integration (anti-windup)
    if not ((u >= 1.0 and e > 0.0) or (u <= -1.0 and e < 0.0)):
        aux[L.FC_INT] += p[K_FKI] * e * h
    return min(1.0, max(-1.0, u))
