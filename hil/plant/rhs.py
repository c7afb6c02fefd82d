"""The plant's right-hand side: oil flows [m^3/s], forces [N], torques [N*m] and powers [W].

:func:`rhs` composes the component laws of :mod:`hil.plant.laws` at the seams of the
plant: the EHA circuit (pump, load-holding, differential, check and relief valves, seal
leakage), the rig's servovalve and load cylinders, the mechanics of rod and crossbeam,
and the motor and pump shaft. Each seam writes its derivatives into ``dy`` and its
powers into ``pw``; the helpers are inlined into :func:`rhs` when it is compiled.

In replay and drives mode (``MODE`` > 0.5) the load-cell force is an input and the load
rig is not simulated; in replay mode (0.5 < ``MODE`` < 1.5) the motor speed is an input
too, tracked by a stiff first-order follower.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant import inputs as U
from hil.plant.inputs import lerp
from hil.plant.laws import (
    check_valve,
    friction_force,
    motor_loss,
    orifice,
    pump_torque,
    relief,
    valve_block_flow,
)
from hil.plant.pack import (
    K_AA,
    K_ALA,
    K_ALP,
    K_AP,
    K_CSTOP,
    K_CVCR,
    K_CVFULL,
    K_CYL_LEAK,
    K_DISP,
    K_DLEAK,
    K_DPLAM,
    K_F0,
    K_FCL,
    K_FCN,
    K_FCP,
    K_FS,
    K_FV,
    K_FVL,
    K_HC1,
    K_HC2,
    K_J,
    K_KCV,
    K_KD,
    K_KLH,
    K_KPCV,
    K_KSTOP,
    K_KSV,
    K_KSVL,
    K_LCU,
    K_LHLEAK,
    K_LIDLE,
    K_LW,
    K_MODE,
    K_MPIST,
    K_MRIG,
    K_PCVCR,
    K_PCVFULL,
    K_PLE,
    K_PLI,
    K_PREF,
    K_PS,
    K_PT,
    K_RVG,
    K_RVSET,
    K_STROKE,
    K_TC,
    K_TP,
    K_TV,
    K_VEPS,
    K_VS,
    K_WSV,
    K_ZSV,
)
from hil.plant.state import pressures

# replay mode: the prescribed motor speed is tracked with this time constant [s]
TAU_REPLAY = 2e-4


@njit(cache=True, inline="always")
def _port_valves(
    p_port: float, p_chamber: float, p_acc: float, s_lh: float, s_diff: float, p: np.ndarray
) -> tuple[float, float, float, float]:
    """(q_lh, q_cv, q_diff, q_inlet) [m^3/s] of one pump port at openings s_lh, s_diff [-].

    Into its chamber through the load-holding valve (with poppet leakage) and its parallel
    check valve, to the accumulator through the differential valve, and back from the
    accumulator through the pump-inlet check valve.
    """
    # all parameters first: an array alive across the valve-block call would be refcounted
    lam, c1, c2 = p[K_DPLAM], p[K_HC1], p[K_HC2]
    k_lh, lh_leak, k_cv, cv_crack, cv_full = p[K_KLH], p[K_LHLEAK], p[K_KCV], p[K_CVCR], p[K_CVFULL]
    k_d, d_leak, k_in, in_crack, in_full = p[K_KD], p[K_DLEAK], p[K_KPCV], p[K_PCVCR], p[K_PCVFULL]
    q_lh, q_cv = valve_block_flow(k_lh, s_lh, lh_leak, k_cv, cv_crack, cv_full,
                                  p_port - p_chamber, lam, c1, c2)
    q_diff = orifice(k_d, s_diff, p_port - p_acc, lam) + d_leak * (p_port - p_acc)
    q_inlet = check_valve(k_in, in_crack, in_full, p_acc - p_port, lam)
    return q_lh, q_cv, q_diff, q_inlet


@njit(cache=True, inline="always")
def _eha_circuit(
    alg: np.ndarray, w: float, ub: np.ndarray, p: np.ndarray,
    port_a: tuple[float, float, float, float], port_b: tuple[float, float, float, float],
    dy: np.ndarray, pw: np.ndarray,
) -> tuple[float, float]:
    """Oil balance of the EHA's five volumes at pump speed w [rad/s]; (q_pump, q_acc) [m^3/s].

    ``port_a``, ``port_b``: the valve flows of pump ports A (piston side) and B (rod side),
    see :func:`_port_valves`. Writes dy of OIL_PIST, OIL_ROD, OIL_A, OIL_B, OIL_LP
    [m^3/s] and the powers [W] lost on the hydraulic paths (pump leakage, valves, relief
    valves, piston seal).
    """
    pp, pr, pa, pb, pl = alg[L.A_P_PIST], alg[L.A_P_ROD], alg[L.A_P_A], alg[L.A_P_B], alg[L.A_P_LP]
    q_lhp, q_cvp, q_dp, q_ca = port_a
    q_lhr, q_cvr, q_dr, q_cb = port_b
    q_pump = p[K_DISP] * w
    q_li = p[K_PLI] * (pa - pb)
    q_lea = p[K_PLE] * (pa - pl)
    q_leb = p[K_PLE] * (pb - pl)
    # chamber relief to the low-pressure side, piston seal leakage
    q_rvp = relief(p[K_RVG], p[K_RVSET], pp - pl)
    q_rvr = relief(p[K_RVG], p[K_RVSET], pr - pl)
    q_cl = p[K_CYL_LEAK] * (pp - pr)

    dy[L.OIL_PIST] = q_lhp + q_cvp - q_rvp - q_cl
    dy[L.OIL_ROD] = q_lhr + q_cvr - q_rvr + q_cl
    dy[L.OIL_A] = q_pump - q_li - q_lea - q_lhp - q_cvp - q_dp + q_ca
    dy[L.OIL_B] = -q_pump + q_li - q_leb - q_lhr - q_cvr - q_dr + q_cb
    q_acc = q_lea + q_leb + q_dp + q_dr - q_ca - q_cb + q_rvp + q_rvr
    q_out = ub[U.LPLEAK] * (pl - p[K_PREF])  # injected external leak (fault)
    dy[L.OIL_LP] = q_acc - q_out

    pw[L.P_PUMP_LEAKAGE] = q_li * (pa - pb) + q_lea * (pa - pl) + q_leb * (pb - pl)
    pw[L.P_LH_PIST] = q_lhp * (pa - pp)
    pw[L.P_LH_ROD] = q_lhr * (pb - pr)
    pw[L.P_CV_PIST] = q_cvp * (pa - pp)
    pw[L.P_CV_ROD] = q_cvr * (pb - pr)
    pw[L.P_DIFF_PIST] = q_dp * (pa - pl)
    pw[L.P_DIFF_ROD] = q_dr * (pb - pl)
    pw[L.P_CV_ACC_A] = q_ca * (pl - pa)
    pw[L.P_CV_ACC_B] = q_cb * (pl - pb)
    pw[L.P_RELIEF] = q_rvp * (pp - pl) + q_rvr * (pr - pl) + q_out * (pl - p[K_PREF])
    pw[L.P_CYL_LEAKAGE] = q_cl * (pp - pr)
    return q_pump, q_acc


@njit(cache=True, inline="always")
def _servovalve(
    y: np.ndarray, ub: np.ndarray, alg: np.ndarray, p: np.ndarray, force_given: bool,
    dy: np.ndarray, pw: np.ndarray,
) -> None:
    """The rig servovalve (critically lapped 4/3, centre leakage) feeding the load cylinders.

    The spool (XSV, VSV) follows the command ``ub[U.USV]`` as a second-order lag. Writes
    dy of OIL_L1, OIL_L2 [m^3/s], XSV, VSV and the valve's loss and the supply's power
    [W]. With the load-cell force given the load rig stands still.
    """
    p1, p2 = alg[L.A_P_L1], alg[L.A_P_L2]
    xs, vs, u = y[L.XSV], y[L.VSV], ub[U.USV]
    lam, ps, pt, ksv, kl = p[K_DPLAM], p[K_PS], p[K_PT], p[K_KSV], p[K_KSVL]
    wsv, zsv = p[K_WSV], p[K_ZSV]
    xp = xs if xs > 0.0 else 0.0
    xn = -xs if xs < 0.0 else 0.0
    qs1 = orifice(ksv, xp, ps - p1, lam) + kl * (ps - p1)
    qt1 = orifice(ksv, xn, p1 - pt, lam) + kl * (p1 - pt)
    qs2 = orifice(ksv, xn, ps - p2, lam) + kl * (ps - p2)
    qt2 = orifice(ksv, xp, p2 - pt, lam) + kl * (p2 - pt)
    d1, d2 = qs1 - qt1, qs2 - qt2
    dxs, dvs = vs, wsv * wsv * (u - xs) - 2.0 * zsv * wsv * vs
    if force_given:
        d1 = d2 = dxs = dvs = 0.0
        qs1 = qt1 = qs2 = qt2 = 0.0
    dy[L.OIL_L1] = d1
    dy[L.OIL_L2] = d2
    dy[L.XSV] = dxs
    dy[L.VSV] = dvs
    pw[L.P_SERVOVALVE] = qs1 * (ps - p1) + qt1 * (p1 - pt) + qs2 * (ps - p2) + qt2 * (p2 - pt)
    pw[L.P_SUPPLY] = ps * (qs1 + qs2) - pt * (qt1 + qt2)


@njit(cache=True, inline="always")
def _end_stop(x: float, v: float, stroke: float, k: float, c: float) -> tuple[float, float]:
    """(force [N], power [W] dissipated) of the end-stop contact (stiffness k [N/m],
    damping c [N*s/m]) at rod position x [m] and velocity v [m/s]."""
    if x > stroke:
        return -k * (x - stroke) - c * v, c * v * v
    if x < 0.0:
        return -k * x - c * v, c * v * v
    return 0.0, 0.0


@njit(cache=True, inline="always")
def _mechanics(
    y: np.ndarray, th: float, ub: np.ndarray, alg: np.ndarray, p: np.ndarray,
    force_given: bool,
) -> tuple[float, float, float, float, float, float]:
    """EHA rod and crossbeam moving as one body, the load cell between them.

    Returns (acceleration [m/s^2], f_lc, f_fric, f_fric_l, f_cyl [N], end-stop power
    [W]): the load-cell, seal friction, load-rig friction and cylinder forces. With the
    load-cell force given (interpolated from ``ub``) only the EHA piston and rod move
    under it and the load rig stands still. (It returns rather than writes: ``dy`` and
    ``pw`` alive across its divisions would cost two reference counts a call.)
    """
    x, v = y[L.X], y[L.V]
    f0, f1 = ub[U.F0], ub[U.F1]  # read in every mode, used only with the force given
    m_pist, m_rig = p[K_MPIST], p[K_MRIG]
    f_cyl = alg[L.A_P_PIST] * p[K_AP] - alg[L.A_P_ROD] * p[K_AA] - p[K_F0]
    sg = math.tanh(v / p[K_VEPS])
    f_fric = friction_force(v, p[K_FCP], p[K_FCN], p[K_FS], p[K_VS], p[K_FV], sg)
    f_l = alg[L.A_P_L1] * p[K_ALP] - alg[L.A_P_L2] * p[K_ALA]
    f_fric_l = p[K_FCL] * sg + p[K_FVL] * v
    f_stop, p_stop = _end_stop(x, v, p[K_STROKE], p[K_KSTOP], p[K_CSTOP])
    if force_given:
        f_lc = lerp(f0, f1, th)
        acc = (f_cyl - f_fric + f_stop + f_lc) / m_pist
        f_fric_l = 0.0
    else:
        m_tot = m_pist + m_rig
        acc = (f_cyl - f_fric + f_stop + f_l - f_fric_l) / m_tot
        f_lc = f_l - f_fric_l - m_rig * acc
    return acc, f_lc, f_fric, f_fric_l, f_cyl, p_stop


@njit(cache=True, inline="always")
def _shaft(
    y: np.ndarray, th: float, ub: np.ndarray, alg: np.ndarray, p: np.ndarray,
    speed_given: bool, dy: np.ndarray, pw: np.ndarray,
) -> float:
    """Motor and pump shaft: writes dy of OMEGA and the shaft, friction, motor-loss and
    electric powers [W]; returns the pump's torque [N*m] (pressure + friction).

    With the speed given (interpolated from ``ub``, its slope fed forward so that a ramp
    is tracked without lag) the motor torque is the one the follower implies.
    """
    w = y[L.OMEGA]
    dpp = alg[L.A_P_A] - alg[L.A_P_B]
    w0, w1, dw, tm_in, enabled = ub[U.W0], ub[U.W1], ub[U.DW], ub[U.TM], ub[U.EN] > 0.5
    inertia, lcu, lw, lidle = p[K_J], p[K_LCU], p[K_LW], p[K_LIDLE]
    t_pump, t_fric = pump_torque(w, dpp, p[K_DISP], p[K_TC], p[K_TV], p[K_TP])
    if speed_given:
        w_in = lerp(w0, w1, th)
        dw_dt = (w_in - w) / TAU_REPLAY + dw
        tm = t_pump + inertia * dw_dt
    else:
        tm = tm_in
        dw_dt = (tm - t_pump) / inertia
    loss = motor_loss(tm, w, lcu, lw, lidle) if enabled else 0.0
    dy[L.OMEGA] = dw_dt
    pw[L.P_SHAFT] = tm * w
    pw[L.P_PUMP_FRICTION] = t_fric * w
    pw[L.P_MOTOR_LOSS] = loss
    pw[L.P_ELEC] = tm * w + loss
    return t_pump


@njit(cache=True)
def rhs(
    y: np.ndarray,
    th: float,
    ub: np.ndarray,
    p: np.ndarray,
    dy: np.ndarray,
    pw: np.ndarray,
    alg: np.ndarray,
) -> None:
    """dy/dt of the implicit state, the powers [W] and algebraic outputs at substep fraction th.

    ``ub`` is the substep input vector (:mod:`hil.plant.inputs`); ``alg`` gets the
    pressures [Pa] and the load-cell force, acceleration, accumulator flow, pump torque
    and flow, friction and cylinder forces.
    """
    pressures(y, p, alg)
    force_given = p[K_MODE] > 0.5  # replay or drives mode
    speed_given = force_given and p[K_MODE] < 1.5  # replay mode
    pl = alg[L.A_P_LP]
    port_a = _port_valves(alg[L.A_P_A], alg[L.A_P_PIST], pl, lerp(ub[U.LHP0], ub[U.LHP1], th),
                          lerp(ub[U.DP0], ub[U.DP1], th), p)
    port_b = _port_valves(alg[L.A_P_B], alg[L.A_P_ROD], pl, lerp(ub[U.LHR0], ub[U.LHR1], th),
                          lerp(ub[U.DR0], ub[U.DR1], th), p)
    q_pump, q_acc = _eha_circuit(alg, y[L.OMEGA], ub, p, port_a, port_b, dy, pw)
    _servovalve(y, ub, alg, p, force_given, dy, pw)
    acc, f_lc, f_fric, f_fric_l, f_cyl, p_stop = _mechanics(y, th, ub, alg, p, force_given)
    v = y[L.V]
    dy[L.X] = v
    dy[L.V] = acc
    pw[L.P_CYL_FRICTION] = f_fric * v
    pw[L.P_STOP] = p_stop
    pw[L.P_RIG_FRICTION] = f_fric_l * v
    pw[L.P_LOAD] = f_lc * v
    t_pump = _shaft(y, th, ub, alg, p, speed_given, dy, pw)
    pw[L.P_ACC] = pl * q_acc
    alg[L.A_F_LC] = f_lc
    alg[L.A_ACC] = acc
    alg[L.A_Q_ACC] = q_acc
    alg[L.A_T_PUMP] = t_pump
    alg[L.A_Q_PUMP] = q_pump
    alg[L.A_F_FRIC] = f_fric
    alg[L.A_F_CYL] = f_cyl
