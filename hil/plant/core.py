"""The compiled plant core: right-hand side, device firmware behaviour and the integrator.

Numerical scheme
----------------
The hydraulic states are *oil volumes* at reference pressure (conserved
quantities); pressures follow from an equation of state, so oil is conserved
to round-off and cavitation needs no special case. The small port volumes make
the system stiff (time constants of a few microseconds), so the implicit
states are integrated with Alexander's two-stage SDIRK method (L-stable,
order 2) at a fixed substep, with a simplified Newton iteration on a
finite-difference Jacobian that is formed once per control period and
refreshed whenever Newton is slow. Devices whose dynamics are linear and
driven by zero-order-hold inputs (valve coils and spools, inverter current
loop) are advanced exactly at each substep and enter the implicit stages as
linear interpolants. Energies are integrated with the same quadrature as the
states, so the loss breakdown closes the energy balance.

Everything here is pure numeric code on flat arrays (see :mod:`layout`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from firmware_model.inverter import inverter_torque
from firmware_model.valve_driver import lh_spool, switching_valve
from hil.plant.laws import (
    check_valve,
    friction_force,
    gas_energy,
    gas_pressure,
    liquid_energy,
    liquid_pressure,
    orifice,
    reg_sqrt,
    relief,
    valve_block_flow,
)
from hil.plant.pack import (
    K_AA,
    K_AIR,
    K_ALA,
    K_ALP,
    K_AP,
    K_B,
    K_COMP,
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
    K_FFF,
    K_FKD,
    K_FKI,
    K_FKP,
    K_FS,
    K_FTAU,
    K_FV,
    K_FVL,
    K_HC1,
    K_HC2,
    K_ICR,
    K_IFULL,
    K_IMAX,
    K_J,
    K_JREUSE,
    K_KCV,
    K_KD,
    K_KI,
    K_KLH,
    K_KP,
    K_KPCV,
    K_KSTOP,
    K_KSV,
    K_KSVL,
    K_LCU,
    K_LHLEAK,
    K_LIDLE,
    K_LSTROKE,
    K_LW,
    K_MODE,
    K_MPIST,
    K_MRIG,
    K_NAIR,
    K_NGAS,
    K_NMAX,
    K_NSLOT,
    K_NSUB,
    K_NTOL,
    K_P0,
    K_PCAV,
    K_PCVCR,
    K_PCVFULL,
    K_PLE,
    K_PLI,
    K_PMAX,
    K_PREF,
    K_PS,
    K_PT,
    K_PVAP,
    K_RVG,
    K_RVSET,
    K_SFN,
    K_SFQ,
    K_SFR,
    K_SPN,
    K_SPQ,
    K_SPR,
    K_STQ,
    K_STROKE,
    K_SWQ,
    K_SXN,
    K_SXQ,
    K_SXR,
    K_TC,
    K_TCOIL,
    K_TIMEOUT,
    K_TLH,
    K_TP,
    K_TPEAK,
    K_TSW,
    K_TTAU,
    K_TV,
    K_UDC,
    K_V0,
    K_VDEAD,
    K_VEPS,
    K_VGAS,
    K_VL0,
    K_VLINE,
    K_VPORT,
    K_VS,
    K_WLAG,
    K_WMAX,
    K_WSV,
    K_ZSV,
    SCALE0,
)

GAMMA = 1.0 - math.sqrt(2.0) / 2.0  # Alexander's SDIRK2

# substep input vector: valve openings at the start (0) and end (1) of the substep, ...
(U_LHP0, U_LHP1, U_LHR0, U_LHR1, U_DP0, U_DP1, U_DR0, U_DR1, U_TM, U_USV, U_EN,
 U_W0, U_W1, U_F0, U_F1, U_LPLEAK, U_DW) = range(17)
NU = 17  # U_DW: replay, slope of the prescribed speed over the slot [rad/s^2]
#: conductance of the injected low-pressure-circuit leak (FAULT_LP_LEAK) [m^3/(s*Pa)]
LP_LEAK = 1e-9
# replay mode: the prescribed motor speed is tracked with this time constant [s]
TAU_REPLAY = 2e-4

# extra slots after the auxiliary state: held command of the drives
HELD0 = L.NAUX
NAUX_TOTAL = L.NAUX + L.NC


@njit(cache=True)
def chamber_volumes(x: float, p: np.ndarray) -> tuple[float, float, float, float]:
    """Volumes [m^3] of piston, rod and the two load-cylinder chambers at rod position x."""
    vmin = 1e-3 * p[K_V0]
    vp = p[K_V0] + p[K_AP] * x
    vr = p[K_V0] + p[K_AA] * (p[K_STROKE] - x)
    xl = x + 0.5 * (p[K_LSTROKE] - p[K_STROKE])
    v1 = p[K_VL0] + p[K_ALP] * xl
    v2 = p[K_VL0] + p[K_ALA] * (p[K_LSTROKE] - xl)
    return max(vp, vmin), max(vr, vmin), max(v1, vmin), max(v2, vmin)


@njit(cache=True)
def pressures(y: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Fill out[A_P_PIST..A_P_L2] with the absolute pressures [Pa] of state y."""
    vp, vr, v1, v2 = chamber_volumes(y[L.X], p)
    b, pref, air, nair = p[K_B], p[K_PREF], p[K_AIR], p[K_NAIR]
    pcav, pvap = p[K_PCAV], p[K_PVAP]
    out[L.A_P_PIST] = liquid_pressure(y[L.OIL_PIST], vp, b, pref, air, nair, pcav, pvap)
    out[L.A_P_ROD] = liquid_pressure(y[L.OIL_ROD], vr, b, pref, air, nair, pcav, pvap)
    out[L.A_P_A] = liquid_pressure(y[L.OIL_A], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    out[L.A_P_B] = liquid_pressure(y[L.OIL_B], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    out[L.A_P_LP] = gas_pressure(
        y[L.OIL_LP], p[K_VGAS], p[K_P0], p[K_NGAS], p[K_VLINE], b, pcav, pvap
    )
    out[L.A_P_L1] = liquid_pressure(y[L.OIL_L1], v1, b, pref, 0.0, nair, pcav, pvap)
    out[L.A_P_L2] = liquid_pressure(y[L.OIL_L2], v2, b, pref, 0.0, nair, pcav, pvap)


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
    """dy/dt of the implicit state, the powers [W] and algebraic outputs at substep fraction th."""
    pressures(y, p, alg)
    pp, pr, pa, pb = alg[L.A_P_PIST], alg[L.A_P_ROD], alg[L.A_P_A], alg[L.A_P_B]
    pl, p1, p2 = alg[L.A_P_LP], alg[L.A_P_L1], alg[L.A_P_L2]
    x, v, w = y[L.X], y[L.V], y[L.OMEGA]
    lam = p[K_DPLAM]
    s_lhp = ub[U_LHP0] + (ub[U_LHP1] - ub[U_LHP0]) * th
    s_lhr = ub[U_LHR0] + (ub[U_LHR1] - ub[U_LHR0]) * th
    s_dp = ub[U_DP0] + (ub[U_DP1] - ub[U_DP0]) * th
    s_dr = ub[U_DR0] + (ub[U_DR1] - ub[U_DR0]) * th

    # --- pump
    q_pump = p[K_DISP] * w
    q_li = p[K_PLI] * (pa - pb)
    q_lea = p[K_PLE] * (pa - pl)
    q_leb = p[K_PLE] * (pb - pl)
    # --- load-holding valves (A->pist, B->rod) with poppet leakage, parallel check valves
    c1, c2 = p[K_HC1], p[K_HC2]
    q_lhp, q_cvp = valve_block_flow(p[K_KLH], s_lhp, p[K_LHLEAK], p[K_KCV], p[K_CVCR],
                                    p[K_CVFULL], pa - pp, lam, c1, c2)
    q_lhr, q_cvr = valve_block_flow(p[K_KLH], s_lhr, p[K_LHLEAK], p[K_KCV], p[K_CVCR],
                                    p[K_CVFULL], pb - pr, lam, c1, c2)
    # --- differential valves (port -> accumulator), pump-inlet check valves (accumulator -> port)
    q_dp = orifice(p[K_KD], s_dp, pa - pl, lam) + p[K_DLEAK] * (pa - pl)
    q_dr = orifice(p[K_KD], s_dr, pb - pl, lam) + p[K_DLEAK] * (pb - pl)
    q_ca = check_valve(p[K_KPCV], p[K_PCVCR], p[K_PCVFULL], pl - pa, lam)
    q_cb = check_valve(p[K_KPCV], p[K_PCVCR], p[K_PCVFULL], pl - pb, lam)
    # --- chamber relief to the low-pressure side, piston seal leakage
    q_rvp = relief(p[K_RVG], p[K_RVSET], pp - pl)
    q_rvr = relief(p[K_RVG], p[K_RVSET], pr - pl)
    q_cl = p[K_CYL_LEAK] * (pp - pr)

    dy[L.OIL_PIST] = q_lhp + q_cvp - q_rvp - q_cl
    dy[L.OIL_ROD] = q_lhr + q_cvr - q_rvr + q_cl
    dy[L.OIL_A] = q_pump - q_li - q_lea - q_lhp - q_cvp - q_dp + q_ca
    dy[L.OIL_B] = -q_pump + q_li - q_leb - q_lhr - q_cvr - q_dr + q_cb
    q_acc = q_lea + q_leb + q_dp + q_dr - q_ca - q_cb + q_rvp + q_rvr
    q_out = ub[U_LPLEAK] * (pl - p[K_PREF])  # injected external leak (fault)
    dy[L.OIL_LP] = q_acc - q_out

    # --- rig servovalve (critically lapped 4/3, centre leakage) and load cylinders
    xs = y[L.XSV]
    xp = xs if xs > 0.0 else 0.0
    xn = -xs if xs < 0.0 else 0.0
    ps, pt, ksv, kl = p[K_PS], p[K_PT], p[K_KSV], p[K_KSVL]
    qs1 = ksv * xp * reg_sqrt(ps - p1, lam) + kl * (ps - p1)
    qt1 = ksv * xn * reg_sqrt(p1 - pt, lam) + kl * (p1 - pt)
    qs2 = ksv * xn * reg_sqrt(ps - p2, lam) + kl * (ps - p2)
    qt2 = ksv * xp * reg_sqrt(p2 - pt, lam) + kl * (p2 - pt)
    dy[L.OIL_L1] = qs1 - qt1
    dy[L.OIL_L2] = qs2 - qt2
    wsv = p[K_WSV]
    dy[L.XSV] = y[L.VSV]
    dy[L.VSV] = wsv * wsv * (ub[U_USV] - xs) - 2.0 * p[K_ZSV] * wsv * y[L.VSV]

    # --- mechanics: EHA rod + crossbeam move as one body, load cell between them
    f_cyl = pp * p[K_AP] - pr * p[K_AA] - p[K_F0]
    f_fric = friction_force(v, p[K_FCP], p[K_FCN], p[K_FS], p[K_VS], p[K_FV], p[K_VEPS])
    f_l = p1 * p[K_ALP] - p2 * p[K_ALA]
    f_fric_l = p[K_FCL] * math.tanh(v / p[K_VEPS]) + p[K_FVL] * v
    f_stop = 0.0
    p_stop = 0.0
    stroke = p[K_STROKE]
    if x > stroke:
        f_stop = -p[K_KSTOP] * (x - stroke) - p[K_CSTOP] * v
        p_stop = p[K_CSTOP] * v * v
    elif x < 0.0:
        f_stop = -p[K_KSTOP] * x - p[K_CSTOP] * v
        p_stop = p[K_CSTOP] * v * v
    replay = p[K_MODE] > 0.5  # replay or drives mode
    if replay:
        # load-cell force prescribed: only the EHA piston + rod move under it
        f_lc = ub[U_F0] + (ub[U_F1] - ub[U_F0]) * th
        acc = (f_cyl - f_fric + f_stop + f_lc) / p[K_MPIST]
        for k in (L.OIL_L1, L.OIL_L2, L.XSV, L.VSV):
            dy[k] = 0.0
        qs1 = qt1 = qs2 = qt2 = 0.0
        f_fric_l = 0.0
    else:
        m_tot = p[K_MPIST] + p[K_MRIG]
        acc = (f_cyl - f_fric + f_stop + f_l - f_fric_l) / m_tot
        f_lc = f_l - f_fric_l - p[K_MRIG] * acc
    dy[L.X] = v
    dy[L.V] = acc

    # --- motor + pump shaft
    dpp = pa - pb
    sgw = math.tanh(w / 1.0)
    t_fric = p[K_TC] * sgw + p[K_TV] * w + p[K_TP] * math.sqrt(dpp * dpp + 1e8) * sgw
    t_pump = p[K_DISP] * dpp + t_fric
    if replay and p[K_MODE] < 1.5:
        # measured speed prescribed: a stiff first-order follower, torque implied
        w_in = ub[U_W0] + (ub[U_W1] - ub[U_W0]) * th
        # with the input's slope fed forward the follower tracks a ramp without lag
        dy[L.OMEGA] = (w_in - w) / TAU_REPLAY + ub[U_DW]
        tm = t_pump + p[K_J] * dy[L.OMEGA]
    else:
        tm = ub[U_TM]
        dy[L.OMEGA] = (tm - t_pump) / p[K_J]

    # --- powers
    pw[L.P_SHAFT] = tm * w
    pw[L.P_PUMP_FRICTION] = t_fric * w
    pw[L.P_PUMP_LEAKAGE] = q_li * dpp + q_lea * (pa - pl) + q_leb * (pb - pl)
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
    pw[L.P_CYL_FRICTION] = f_fric * v
    pw[L.P_STOP] = p_stop
    pw[L.P_RIG_FRICTION] = f_fric_l * v
    pw[L.P_SERVOVALVE] = qs1 * (ps - p1) + qt1 * (p1 - pt) + qs2 * (ps - p2) + qt2 * (p2 - pt)
    pw[L.P_SUPPLY] = ps * (qs1 + qs2) - pt * (qt1 + qt2)
    pw[L.P_LOAD] = f_lc * v
    loss = 0.0
    if ub[U_EN] > 0.5:
        loss = p[K_LCU] * tm * tm + p[K_LW] * abs(w) + p[K_LIDLE]
    pw[L.P_MOTOR_LOSS] = loss
    pw[L.P_ELEC] = tm * w + loss
    pw[L.P_ACC] = pl * q_acc

    alg[L.A_F_LC] = f_lc
    alg[L.A_ACC] = acc
    alg[L.A_Q_ACC] = q_acc
    alg[L.A_T_PUMP] = t_pump
    alg[L.A_Q_PUMP] = q_pump
    alg[L.A_F_FRIC] = f_fric
    alg[L.A_F_CYL] = f_cyl


@njit(cache=True)
def stored_energy(y: np.ndarray, p: np.ndarray) -> float:
    """Energy stored in the plant [J]: kinetic, rotational, gas, oil compression, end stop."""
    alg = np.empty(L.NALG)
    pressures(y, p, alg)
    vp, vr, v1, v2 = chamber_volumes(y[L.X], p)
    b, pref = p[K_B], p[K_PREF]
    e = 0.5 * (p[K_MPIST] + p[K_MRIG]) * y[L.V] ** 2 + 0.5 * p[K_J] * y[L.OMEGA] ** 2
    e += gas_energy(y[L.OIL_LP], p[K_VGAS], p[K_P0], p[K_NGAS])
    e += liquid_energy(y[L.OIL_PIST], vp, alg[L.A_P_PIST], b, pref)
    e += liquid_energy(y[L.OIL_ROD], vr, alg[L.A_P_ROD], b, pref)
    e += liquid_energy(y[L.OIL_A], p[K_VPORT], alg[L.A_P_A], b, pref)
    e += liquid_energy(y[L.OIL_B], p[K_VPORT], alg[L.A_P_B], b, pref)
    e += liquid_energy(y[L.OIL_L1], v1, alg[L.A_P_L1], b, pref)
    e += liquid_energy(y[L.OIL_L2], v2, alg[L.A_P_L2], b, pref)
    x = y[L.X]
    if x > p[K_STROKE]:
        e += 0.5 * p[K_KSTOP] * (x - p[K_STROKE]) ** 2
    elif x < 0.0:
        e += 0.5 * p[K_KSTOP] * x * x
    return e


# ------------------------------------------------------------------ small dense linear algebra
@njit(cache=True)
def lu_factor(a: np.ndarray, piv: np.ndarray) -> bool:
    """In-place LU with partial pivoting; False if singular."""
    n = a.shape[0]
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        piv[k] = m
        if big == 0.0:
            return False
        if m != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[m, j]
                a[m, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
    return True


@njit(cache=True)
def lu_solve(a: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:
    """Solve in place a x = b with the factors from :func:`lu_factor`."""
    n = a.shape[0]
    for k in range(n):
        m = piv[k]
        if m != k:
            t = b[k]
            b[k] = b[m]
            b[m] = t
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@njit(cache=True)
def _jacobian(y: np.ndarray, th: float, ub: np.ndarray, p: np.ndarray, jac: np.ndarray) -> None:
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
def _newton_matrix(jac: np.ndarray, hg: float, m: np.ndarray, piv: np.ndarray) -> bool:
    n = L.NY
    for i in range(n):
        for j in range(n):
            m[i, j] = -hg * jac[i, j]
        m[i, i] += 1.0
    return lu_factor(m, piv)


@njit(cache=True)
def _stage(
    ybase: np.ndarray,
    yguess: np.ndarray,
    th: float,
    hg: float,
    ub: np.ndarray,
    p: np.ndarray,
    m: np.ndarray,
    piv: np.ndarray,
    f: np.ndarray,
    pw: np.ndarray,
    alg: np.ndarray,
) -> int:
    """Solve Y = ybase + hg*f(Y) in place in yguess; returns iterations used, -1 on failure."""
    n = L.NY
    tol = p[K_NTOL]
    maxit = int(p[K_NMAX])
    g = np.empty(n)
    prev = 1e300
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
        if norm <= tol:
            return it + 1
        if it > 1 and norm > 0.9 * prev:
            return -1  # not contracting: the Jacobian is stale
        prev = norm
    return -1


@njit(cache=True)
def sdirk_step(
    y: np.ndarray,
    h: float,
    ub: np.ndarray,
    p: np.ndarray,
    f0: np.ndarray,
    jac: np.ndarray,
    m: np.ndarray,
    piv: np.ndarray,
    energy: np.ndarray,
    alg: np.ndarray,
    jac_fresh: bool,
) -> int:
    """One SDIRK2 substep of length h, in place.

    On entry f0 = f(y); on exit f0 = f(y_new) (from the last Newton
    evaluation), alg holds the algebraic outputs there and ``energy`` has
    gained h*((1-g)*pw(Y1) + g*pw(Y2)). ``m``/``piv`` hold the factored Newton
    matrix I - h*g*J, refreshed here if Newton stalls. Returns the Newton
    iterations used, or -1 if the step failed even with a fresh Jacobian.
    """
    n = L.NY
    g = GAMMA
    hg = h * g
    f1 = np.empty(n)
    f2 = np.empty(n)
    pw1 = np.empty(L.NPOW)
    pw2 = np.empty(L.NPOW)
    y1 = np.empty(n)
    y2 = np.empty(n)
    yb = np.empty(n)
    for attempt in range(2):
        for i in range(n):
            y1[i] = y[i] + hg * f0[i]
        it1 = _stage(y, y1, g, hg, ub, p, m, piv, f1, pw1, alg)
        it2 = -1
        if it1 > 0:
            for i in range(n):
                yb[i] = y[i] + h * (1.0 - g) * f1[i]
                y2[i] = y[i] + h * f1[i]
            it2 = _stage(yb, y2, 1.0, hg, ub, p, m, piv, f2, pw2, alg)
        if it1 > 0 and it2 > 0:
            for i in range(n):
                y[i] = y2[i]
                f0[i] = f2[i]
            for k in range(L.NPOW):
                energy[k] += h * ((1.0 - g) * pw1[k] + g * pw2[k])
            return it1 + it2
        if attempt == 0 and not jac_fresh:
            _jacobian(y, 0.5, ub, p, jac)
            if not _newton_matrix(jac, hg, m, piv):
                return -1
            jac_fresh = True
            continue
        break
    return -1


@njit(cache=True)
def _substep(
    y: np.ndarray,
    h: float,
    ub: np.ndarray,
    p: np.ndarray,
    f0: np.ndarray,
    jac: np.ndarray,
    m: np.ndarray,
    piv: np.ndarray,
    energy: np.ndarray,
    alg: np.ndarray,
    fresh: bool,
) -> int:
    """One substep, split adaptively (down to h/2**12) where Newton fails.

    A pressure shock (a valve opening onto a loaded chamber, a check valve
    cracking) can defeat Newton at the nominal substep; the interval is then
    covered by halved steps, with the valve openings interpolated within it.
    Returns Newton iterations used or -1. On return ``m`` is factored for h again.
    """
    it = sdirk_step(y, h, ub, p, f0, jac, m, piv, energy, alg, fresh)
    if it > 0:
        return it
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
        for j in range(4):
            s0 = ub[2 * j]
            s1 = ub[2 * j + 1]
            ubs[2 * j] = s0 + (s1 - s0) * a
            ubs[2 * j + 1] = s0 + (s1 - s0) * b
        hs = h * frac
        rhs(y, 0.0, ubs, p, f0, pw, alg)
        _jacobian(y, 0.5, ubs, p, jac)
        if not _newton_matrix(jac, hs * GAMMA, m, piv):
            return -1
        it = sdirk_step(y, hs, ubs, p, f0, jac, m, piv, energy, alg, True)
        if it > 0:
            total += it
            a = b
            if level > 1:
                level -= 1
        else:
            level += 1
            if level > 12:
                return -1
    if not _newton_matrix(jac, h * GAMMA, m, piv):
        return -1
    return total


@njit(cache=True)
def _rig_force_control(aux: np.ndarray, f_set: float, alg: np.ndarray, y: np.ndarray,
                       p: np.ndarray, h: float) -> float:
    """HiL force controller: PID on the load-cell force + feed-forward of the servovalve
    opening from the EHA velocity PREDICTED from pump speed and valve states."""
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


@njit(cache=True)
def _splitmix(rng: np.ndarray) -> float:
    z = rng[0] + np.uint64(0x9E3779B97F4A7C15)
    rng[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _gauss(rng: np.ndarray) -> float:
    u1 = _splitmix(rng)
    u2 = _splitmix(rng)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def _sense(value: float, noise: float, res: float, lo: float, hi: float, rng: np.ndarray) -> float:
    v = value
    if noise > 0.0:
        v += noise * _gauss(rng)
    if res > 0.0:
        v = res * math.floor(v / res + 0.5)
    return min(hi, max(lo, v))


@njit(cache=True)
def measure(y: np.ndarray, aux: np.ndarray, alg: np.ndarray, p: np.ndarray, rng: np.ndarray,
            meas: np.ndarray) -> None:
    """Sensor nodes and drive feedback: range, noise, quantisation (sampled once a period)."""
    pr_, pn, pq = p[K_SPR], p[K_SPN], p[K_SPQ]
    meas[L.M_P_PIST] = _sense(alg[L.A_P_PIST], pn, pq, 0.0, pr_, rng)
    meas[L.M_P_ROD] = _sense(alg[L.A_P_ROD], pn, pq, 0.0, pr_, rng)
    meas[L.M_P_A] = _sense(alg[L.A_P_A], pn, pq, 0.0, pr_, rng)
    meas[L.M_P_B] = _sense(alg[L.A_P_B], pn, pq, 0.0, pr_, rng)
    meas[L.M_P_ACC] = _sense(alg[L.A_P_LP], pn, pq, 0.0, pr_, rng)
    # the position sensor sits on the crossbeam: the coupling's deflection adds to x
    x_beam = y[L.X] + p[K_COMP] * alg[L.A_F_LC] if p[K_COMP] > 0.0 else y[L.X]
    meas[L.M_X] = _sense(x_beam, p[K_SXN], p[K_SXQ], 0.0, p[K_SXR], rng)
    fr = p[K_SFR]
    meas[L.M_F_LC] = _sense(alg[L.A_F_LC], p[K_SFN], p[K_SFQ], -fr, fr, rng)
    meas[L.M_SPEED] = _sense(y[L.OMEGA], 0.0, p[K_SWQ], -1e5, 1e5, rng)
    meas[L.M_TORQUE] = _sense(aux[L.T_MOTOR], 0.0, p[K_STQ], -1e4, 1e4, rng)
    meas[L.M_U_DC] = p[K_UDC]
    en = aux[L.EN]
    tm, w = aux[L.T_MOTOR], y[L.OMEGA]
    pel = tm * w
    if en > 0.5:
        pel += p[K_LCU] * tm * tm + p[K_LW] * abs(w) + p[K_LIDLE]
    meas[L.M_I_DC] = pel / p[K_UDC]
    meas[L.M_I_LHP] = aux[L.I_LHP]
    meas[L.M_I_LHR] = aux[L.I_LHR]
    meas[L.M_DIFF_PIST] = aux[HELD0 + L.C_DIFF_PIST]
    meas[L.M_DIFF_ROD] = aux[HELD0 + L.C_DIFF_ROD]
    meas[L.M_INV_STATE] = en if aux[L.CMD_AGE] <= p[K_TIMEOUT] else 2.0
    fault = int(aux[HELD0 + L.C_FAULT])
    if fault & L.FAULT_INVERTER:
        meas[L.M_INV_STATE] = 3.0
    meas[L.M_VALVE_FAULT] = float(fault & (L.FAULT_LHP_OPEN | L.FAULT_LHR_OPEN | L.FAULT_DP_OPEN
                                           | L.FAULT_DR_OPEN))


# device set-points latched at the start of a period (see begin_period)
D_WREF, D_ENABLE, D_TLIM, D_ILHP, D_ILHR, D_DP, D_DR, D_FSET = range(8)
ND = 8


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
def _replay_devices(aux: np.ndarray, dev: np.ndarray, p: np.ndarray, hs: float,
                    ub: np.ndarray) -> None:
    """Replay: measured coil currents drive the spools directly; speed and load-cell force
    are interpolated linearly over the period from the previous sample to this one."""
    a = aux[L.REPLAY_SLOT]
    b = a + 1.0 / p[K_NSLOT]
    ub[U_LHP0] = aux[L.S_LHP]
    ub[U_LHR0] = aux[L.S_LHR]
    ub[U_DP0] = aux[L.S_DP]
    ub[U_DR0] = aux[L.S_DR]
    aux[L.I_LHP], aux[L.S_LHP] = lh_spool(dev[D_ILHP], dev[D_ILHP], aux[L.S_LHP], hs,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX], 1e-6, p[K_TLH])
    aux[L.I_LHR], aux[L.S_LHR] = lh_spool(dev[D_ILHR], dev[D_ILHR], aux[L.S_LHR], hs,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX], 1e-6, p[K_TLH])
    aux[L.S_DP] = switching_valve(dev[D_DP], aux[L.S_DP], hs, p[K_TSW])
    aux[L.S_DR] = switching_valve(dev[D_DR], aux[L.S_DR], hs, p[K_TSW])
    ub[U_LHP1] = aux[L.S_LHP]
    ub[U_LHR1] = aux[L.S_LHR]
    ub[U_DP1] = aux[L.S_DP]
    ub[U_DR1] = aux[L.S_DR]
    w_prev, w_now = aux[L.REPLAY_W_PREV], dev[D_WREF]
    f_prev, f_now = aux[L.REPLAY_F_PREV], dev[D_FSET]
    ub[U_W0] = w_prev + (w_now - w_prev) * a
    ub[U_W1] = w_prev + (w_now - w_prev) * b
    ub[U_DW] = (w_now - w_prev) / (hs * p[K_NSLOT])
    ub[U_F0] = f_prev + (f_now - f_prev) * a
    ub[U_F1] = f_prev + (f_now - f_prev) * b
    ub[U_TM] = 0.0
    ub[U_USV] = 0.0
    ub[U_EN] = 1.0
    ub[U_LPLEAK] = 0.0
    aux[L.EN] = 1.0
    aux[L.REPLAY_SLOT] = b


@njit(cache=True)
def devices(aux: np.ndarray, y: np.ndarray, dev: np.ndarray, p: np.ndarray, hs: float,
            alg: np.ndarray, ub: np.ndarray) -> None:
    """One device slot of length hs: inverter, valve driver and spools, rig controller.

    Fills ``ub`` with the inputs the implicit states see over the slot.
    """
    if p[K_MODE] > 0.5 and p[K_MODE] < 1.5:
        _replay_devices(aux, dev, p, hs, ub)
        return
    enable = dev[D_ENABLE] > 0.5
    w_ref = dev[D_WREF]
    if p[K_WLAG] > 0.0:
        aux[L.W_FILT] = w_ref + (aux[L.W_FILT] - w_ref) * math.exp(-hs / p[K_WLAG])
        w_ref = aux[L.W_FILT]
    t_ref, aux[L.T_INT] = inverter_torque(aux[L.T_INT], w_ref, y[L.OMEGA], enable,
                                          dev[D_TLIM], p[K_KP], p[K_KI], p[K_TPEAK],
                                          p[K_PMAX], p[K_WMAX], hs)
    tm = aux[L.T_MOTOR]
    tau = p[K_TTAU]
    tm_new = t_ref + (tm - t_ref) * math.exp(-hs / tau) if tau > 0.0 else t_ref
    aux[L.T_MOTOR] = tm_new
    aux[L.EN] = 1.0 if enable else 0.0
    ub[U_LHP0] = aux[L.S_LHP]
    ub[U_LHR0] = aux[L.S_LHR]
    ub[U_DP0] = aux[L.S_DP]
    ub[U_DR0] = aux[L.S_DR]
    aux[L.I_LHP], aux[L.S_LHP] = lh_spool(dev[D_ILHP], aux[L.I_LHP], aux[L.S_LHP], hs,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX], p[K_TCOIL], p[K_TLH])
    aux[L.I_LHR], aux[L.S_LHR] = lh_spool(dev[D_ILHR], aux[L.I_LHR], aux[L.S_LHR], hs,
                                          p[K_ICR], p[K_IFULL], p[K_IMAX], p[K_TCOIL], p[K_TLH])
    aux[L.S_DP] = switching_valve(dev[D_DP], aux[L.S_DP], hs, p[K_TSW])
    aux[L.S_DR] = switching_valve(dev[D_DR], aux[L.S_DR], hs, p[K_TSW])
    ub[U_LHP1] = aux[L.S_LHP]
    ub[U_LHR1] = aux[L.S_LHR]
    ub[U_DP1] = aux[L.S_DP]
    ub[U_DR1] = aux[L.S_DR]
    ub[U_TM] = tm_new
    ub[U_EN] = aux[L.EN]
    ub[U_LPLEAK] = LP_LEAK if int(aux[HELD0 + L.C_FAULT]) & L.FAULT_LP_LEAK else 0.0
    ub[U_DW] = 0.0
    if p[K_MODE] > 1.5:
        # drives: the measured load-cell force, interpolated over the period, replaces the
        # load rig (its servovalve and controller are not simulated)
        a = aux[L.REPLAY_SLOT]
        b = a + 1.0 / p[K_NSLOT]
        f_prev, f_now = aux[L.REPLAY_F_PREV], dev[D_FSET]
        ub[U_F0] = f_prev + (f_now - f_prev) * a
        ub[U_F1] = f_prev + (f_now - f_prev) * b
        ub[U_W0] = 0.0
        ub[U_W1] = 0.0
        ub[U_USV] = 0.0
        aux[L.REPLAY_SLOT] = b
    else:
        ub[U_USV] = _rig_force_control(aux, dev[D_FSET], alg, y, p, hs)
    aux[L.U_SV] = ub[U_USV]


@njit(cache=True)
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

    The period is split into ``NSLOT`` device slots: the drive firmware (speed
    loop, valve driver) and the rig's force controller update once a slot,
    as digital controllers at NSLOT/period Hz; within a slot the implicit
    states take ``substeps`` SDIRK2 steps. ``work`` is a (2*NY+3, NY) scratch
    array that keeps the Newton matrix between calls.
    Returns the Newton iterations used, or -1 if the integrator failed.
    """
    n = L.NY
    nslot = int(p[K_NSLOT])
    nint = int(p[K_NSUB])
    hs = period / nslot
    h = hs / nint
    jac = work[0:n]
    m = work[n : 2 * n]
    pivf = work[2 * n]
    f0 = work[2 * n + 1]
    flags = work[2 * n + 2]
    piv = np.empty(n, np.int64)
    dev = np.empty(ND)
    begin_period(aux, cmd, y, p, period, dev)
    ub = np.empty(NU)
    ubs = np.empty(NU)
    pw = np.empty(L.NPOW)
    iters = 0
    pressures(y, p, alg)
    for k in range(nslot):
        devices(aux, y, dev, p, hs, alg, ub)
        for i in range(NU):
            ubs[i] = ub[i]
        for j in range(nint):
            a = j / nint
            b = (j + 1) / nint
            for q in range(4):
                s0 = ub[2 * q]
                s1 = ub[2 * q + 1]
                ubs[2 * q] = s0 + (s1 - s0) * a
                ubs[2 * q + 1] = s0 + (s1 - s0) * b
            fresh = False
            if k == 0 and j == 0:
                rhs(y, 0.0, ubs, p, f0, pw, alg)
                # keep last period's Newton matrix while Newton converged fast with it
                if flags[0] != 1.0 or flags[1] != h or flags[2] > p[K_JREUSE] * nslot * nint:
                    _jacobian(y, 0.5, ubs, p, jac)
                    if not _newton_matrix(jac, h * GAMMA, m, piv):
                        return -1
                    fresh = True
                else:
                    for i in range(n):
                        piv[i] = int(pivf[i])
            it = _substep(y, h, ubs, p, f0, jac, m, piv, energy, alg, fresh)
            if it < 0:
                return -1
            iters += it
        aux[L.TIME] += hs
        aux[L.F_LC] = alg[L.A_F_LC]
    aux[L.REPLAY_W_PREV] = dev[D_WREF]
    aux[L.REPLAY_F_PREV] = dev[D_FSET]
    for i in range(n):
        pivf[i] = piv[i]
    flags[0] = 1.0
    flags[1] = h
    flags[2] = iters
    pressures(y, p, alg)
    measure(y, aux, alg, p, rng, meas)
    return iters


@njit(cache=True)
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
