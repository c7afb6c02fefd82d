"""The analytic Jacobian of the right-hand side, d(dy/dt)/dy, for the Newton iteration.

:func:`jacobian` differentiates :func:`hil.plant.rhs.rhs` law by law with the chain rule:
each pressure through its equation of state (oil volume, and the rod position through
the chamber volume), each flow through its pressure drop, opening or speed. The
structure follows the circuit: a flow leaves one volume and enters another, so every
column of the hydraulic rows sums to zero, as the volumes' flows do (oil conservation
holds for the Newton corrections too). The plant test compares it with finite
differences of the right-hand side.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant import inputs as U
from hil.plant.inputs import opening, slot_at
from hil.plant.laws import reg_sqrt, valve_block_flow
from hil.plant.pack import (
    K_AA,
    K_AIR,
    K_ALA,
    K_ALP,
    K_AP,
    K_B,
    K_CSTOP,
    K_CVCR,
    K_CVFULL,
    K_CYL_LEAK,
    K_DISP,
    K_DLEAK,
    K_DPLAM,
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
    K_LHLEAK,
    K_LSTROKE,
    K_MODE,
    K_MPIST,
    K_MRIG,
    K_NAIR,
    K_NGAS,
    K_P0,
    K_PCAV,
    K_PCVCR,
    K_PCVFULL,
    K_PLE,
    K_PLI,
    K_PREF,
    K_PS,
    K_PT,
    K_PVAP,
    K_RVG,
    K_RVSET,
    K_STROKE,
    K_TC,
    K_TP,
    K_TV,
    K_V0,
    K_VEPS,
    K_VGAS,
    K_VL0,
    K_VLINE,
    K_VPORT,
    K_VS,
    K_WSV,
    K_ZSV,
)

# replay mode: the prescribed motor speed is tracked with this time constant [s]
# (the value of hil.plant.rhs.TAU_REPLAY; rhs imports nothing from here)
TAU_REPLAY = 2e-4


@njit(cache=True, inline="always", error_model="numpy")
def d_reg_sqrt(dp: float, dp_lam: float) -> float:
    """d/d(dp) of :func:`hil.plant.laws.reg_sqrt`."""
    s = dp * dp + dp_lam * dp_lam
    return (1.0 - 0.5 * dp * dp / s) / math.sqrt(math.sqrt(s))


@njit(cache=True, inline="always", error_model="numpy")
def d_softplus(x: float, w: float) -> float:
    """d/dx of :func:`hil.plant.laws.softplus` (the logistic function of x/w)."""
    z = x / w
    if z > 30.0:
        return 1.0
    if z < -30.0:
        return math.exp(z) if z > -36.0 else 0.0
    return 1.0 / (1.0 + math.exp(-z))


@njit(cache=True, inline="always", error_model="numpy")
def d_check_valve(k: float, cracking: float, full_dp: float, dp: float, dp_lam: float) -> float:
    """d/d(dp) of :func:`hil.plant.laws.check_valve`."""
    if dp - cracking >= full_dp:  # fully open
        return k * d_reg_sqrt(dp, dp_lam)
    w = 0.1 * full_dp
    z = (dp - cracking) / w
    if z < -36.0:
        return 0.0
    if z < -30.0:
        sp, dsp = w * math.exp(z), math.exp(z)
    elif z > 30.0:
        sp, dsp = dp - cracking, 1.0
    else:
        e = math.exp(z)
        sp, dsp = w * math.log1p(e), e / (1.0 + e)
    op = sp / full_dp
    dop = dsp / full_dp
    if op > 1.0:
        op, dop = 1.0, 0.0
    return k * (dop * reg_sqrt(dp, dp_lam) + op * d_reg_sqrt(dp, dp_lam))


@njit(cache=True, inline="always", error_model="numpy")
def d_valve_block(k_lh: float, s: float, leak: float, k_cv: float, crack: float, full: float,
                  dp: float, dp_lam: float, c1: float, c2: float) -> float:
    """d/d(dp) of the total flow (LH valve + check valve) of
    :func:`hil.plant.laws.valve_block_flow`, through the hose loss if there is one."""
    if (c1 == 0.0 and c2 == 0.0) or dp == 0.0:
        return (k_lh * s * d_reg_sqrt(dp, dp_lam) + leak
                + d_check_valve(k_cv, crack, full, dp, dp_lam))
    q_lh, q_cv = valve_block_flow(k_lh, s, leak, k_cv, crack, full, dp, dp_lam, c1, c2)
    q = q_lh + q_cv
    aq = abs(q)
    pipe = c1 * aq**1.75 + c2 * aq * aq
    x = dp - pipe if q >= 0.0 else dp + pipe  # the drop over the valves
    dq = k_lh * s * d_reg_sqrt(x, dp_lam) + leak + d_check_valve(k_cv, crack, full, x, dp_lam)
    dpipe = 1.75 * c1 * aq**0.75 + 2.0 * c2 * aq
    return dq / (1.0 + dpipe * dq)


@njit(cache=True, error_model="numpy")
def liquid_slope(oil: float, volume: float, bulk: float, p_ref: float, air: float,
                 n_air: float, p_cav: float, p_vap: float) -> tuple[float, float]:
    """(p [Pa], dp/dlr [Pa]) of :func:`hil.plant.laws.liquid_pressure`, lr = ln(oil/volume)."""
    lr = math.log(oil / volume)
    if air > 0.0:
        lr_cav = (p_cav - p_ref) / bulk + air * (1.0 - (p_ref / p_cav) ** (1.0 / n_air))
        slope_cav = 1.0 / bulk + air / (n_air * p_cav) * (p_ref / p_cav) ** (1.0 / n_air)
    else:
        lr_cav = (p_cav - p_ref) / bulk
        slope_cav = 1.0 / bulk
    if lr < lr_cav:
        span = p_cav - p_vap
        e = span * math.exp((lr - lr_cav) / (slope_cav * span))
        return p_vap + e, e / (slope_cav * span)
    if air <= 0.0:
        return p_ref + bulk * lr, bulk
    # entrained air: the Newton solution of the law, then the slope of its inverse
    p = p_ref + bulk * lr
    if p < p_cav:
        p = p_cav
    for _ in range(50):
        q = (p_ref / p) ** (1.0 / n_air)
        g = (p - p_ref) / bulk + air * (1.0 - q) - lr
        dg = 1.0 / bulk + air * q / (n_air * p)
        p_new = p - g / dg
        if p_new < 0.5 * p:
            p_new = 0.5 * p
        if abs(p_new - p) <= 1e-13 * p:
            p = p_new
            break
        p = p_new
    q = (p_ref / p) ** (1.0 / n_air)
    return p, 1.0 / (1.0 / bulk + air * q / (n_air * p))


@njit(cache=True, error_model="numpy")
def gas_slope(oil: float, gas_volume: float, p0: float, n: float, line_volume: float,
              bulk: float, p_cav: float, p_vap: float) -> tuple[float, float]:
    """(p [Pa], dp/d(oil) [Pa/m^3]) of :func:`hil.plant.laws.gas_pressure`."""
    if oil >= 0.0:
        vg = gas_volume - oil
        if vg < 1e-3 * gas_volume:
            return p0 * 1e3**n, 0.0
        pg = p0 * (gas_volume / vg) ** n
        return pg, n * pg / vg
    filled = line_volume + oil
    if filled < 1e-9 * line_volume:
        filled = 1e-9 * line_volume
        pl, _ = liquid_slope(filled, line_volume, bulk, p0, 0.0, 1.4, p_cav, p_vap)
        return pl, 0.0
    pl, dl = liquid_slope(filled, line_volume, bulk, p0, 0.0, 1.4, p_cav, p_vap)
    return pl, dl / filled


@njit(cache=True, error_model="numpy")
def jacobian(y: np.ndarray, th: float, ub: np.ndarray, p: np.ndarray, jac: np.ndarray) -> None:
    """d(dy/dt)/dy of :func:`hil.plant.rhs.rhs` at (y, th) into ``jac`` (NY x NY)."""
    for i in range(L.NY):
        for k in range(L.NY):
            jac[i, k] = 0.0
    force_given = p[K_MODE] > 0.5
    speed_given = force_given and p[K_MODE] < 1.5
    j, frac = slot_at(ub, th)
    b, pref, air, nair, pcav, pvap = p[K_B], p[K_PREF], p[K_AIR], p[K_NAIR], p[K_PCAV], p[K_PVAP]
    # chamber volumes and their slopes in x
    x = y[L.X]
    vmin = 1e-3 * p[K_V0]
    vp = p[K_V0] + p[K_AP] * x
    dvp = p[K_AP]
    if vp < vmin:
        vp, dvp = vmin, 0.0
    vr = p[K_V0] + p[K_AA] * (p[K_STROKE] - x)
    dvr = -p[K_AA]
    if vr < vmin:
        vr, dvr = vmin, 0.0
    xl = x + 0.5 * (p[K_LSTROKE] - p[K_STROKE])
    v1 = p[K_VL0] + p[K_ALP] * xl
    dv1 = p[K_ALP]
    if v1 < vmin:
        v1, dv1 = vmin, 0.0
    v2 = p[K_VL0] + p[K_ALA] * (p[K_LSTROKE] - xl)
    dv2 = -p[K_ALA]
    if v2 < vmin:
        v2, dv2 = vmin, 0.0
    # pressures and their slopes: d/d(own oil) and d/dx
    pp, g = liquid_slope(y[L.OIL_PIST], vp, b, pref, air, nair, pcav, pvap)
    pp_o, pp_x = g / y[L.OIL_PIST], -g * dvp / vp
    pr, g = liquid_slope(y[L.OIL_ROD], vr, b, pref, air, nair, pcav, pvap)
    pr_o, pr_x = g / y[L.OIL_ROD], -g * dvr / vr
    pa, g = liquid_slope(y[L.OIL_A], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    pa_o = g / y[L.OIL_A]
    pb, g = liquid_slope(y[L.OIL_B], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    pb_o = g / y[L.OIL_B]
    pl, pl_o = gas_slope(y[L.OIL_LP], p[K_VGAS], p[K_P0], p[K_NGAS], p[K_VLINE], b, pcav, pvap)
    p1, g = liquid_slope(y[L.OIL_L1], v1, b, pref, 0.0, nair, pcav, pvap)
    p1_o, p1_x = g / y[L.OIL_L1], -g * dv1 / v1
    p2, g = liquid_slope(y[L.OIL_L2], v2, b, pref, 0.0, nair, pcav, pvap)
    p2_o, p2_x = g / y[L.OIL_L2], -g * dv2 / v2

    # ---- EHA circuit: conductances d(flow)/d(drop) [m^3/(s*Pa)]
    lam, c1, c2 = p[K_DPLAM], p[K_HC1], p[K_HC2]
    s_lhp, s_lhr = opening(ub, U.LHP, j, frac), opening(ub, U.LHR, j, frac)
    s_dp, s_dr = opening(ub, U.DP, j, frac), opening(ub, U.DR, j, frac)
    ga = d_valve_block(p[K_KLH], s_lhp, p[K_LHLEAK], p[K_KCV], p[K_CVCR], p[K_CVFULL],
                       pa - pp, lam, c1, c2)
    gb = d_valve_block(p[K_KLH], s_lhr, p[K_LHLEAK], p[K_KCV], p[K_CVCR], p[K_CVFULL],
                       pb - pr, lam, c1, c2)
    gda = p[K_KD] * s_dp * d_reg_sqrt(pa - pl, lam) + p[K_DLEAK]
    gdb = p[K_KD] * s_dr * d_reg_sqrt(pb - pl, lam) + p[K_DLEAK]
    gca = d_check_valve(p[K_KPCV], p[K_PCVCR], p[K_PCVFULL], pl - pa, lam)
    gcb = d_check_valve(p[K_KPCV], p[K_PCVCR], p[K_PCVFULL], pl - pb, lam)
    grp = p[K_RVG] * d_softplus(pp - pl - p[K_RVSET], 1e4)
    grr = p[K_RVG] * d_softplus(pr - pl - p[K_RVSET], 1e4)
    gli, gle, gcl = p[K_PLI], p[K_PLE], p[K_CYL_LEAK]
    gout = ub[U.LPLEAK]
    # rows: d/d(pp, pr, pa, pb, pl) of each volume's net inflow
    # OIL_PIST = q_lhp + q_cvp - q_rvp - q_cl
    _hyd_row(jac, L.OIL_PIST, -ga - grp - gcl, gcl, ga, 0.0, grp,
             pp_o, pp_x, pr_o, pr_x, pa_o, pb_o, pl_o)
    # OIL_ROD = q_lhr + q_cvr - q_rvr + q_cl
    _hyd_row(jac, L.OIL_ROD, gcl, -gb - grr - gcl, 0.0, gb, grr,
             pp_o, pp_x, pr_o, pr_x, pa_o, pb_o, pl_o)
    # OIL_A = q_pump - q_li - q_lea - q_lhp - q_cvp - q_dp + q_ca
    _hyd_row(jac, L.OIL_A, ga, 0.0, -gli - gle - ga - gda - gca, gli, gle + gda + gca,
             pp_o, pp_x, pr_o, pr_x, pa_o, pb_o, pl_o)
    # OIL_B = -q_pump + q_li - q_leb - q_lhr - q_cvr - q_dr + q_cb
    _hyd_row(jac, L.OIL_B, 0.0, gb, gli, -gli - gle - gb - gdb - gcb, gle + gdb + gcb,
             pp_o, pp_x, pr_o, pr_x, pa_o, pb_o, pl_o)
    # OIL_LP = q_lea + q_leb + q_dp + q_dr - q_ca - q_cb + q_rvp + q_rvr - q_out
    _hyd_row(jac, L.OIL_LP, grp, grr, gle + gda + gca, gle + gdb + gcb,
             -2.0 * gle - gda - gdb - gca - gcb - grp - grr - gout,
             pp_o, pp_x, pr_o, pr_x, pa_o, pb_o, pl_o)
    jac[L.OIL_A, L.OMEGA] = p[K_DISP]
    jac[L.OIL_B, L.OMEGA] = -p[K_DISP]

    # ---- servovalve and load cylinders
    if not force_given:
        xs = y[L.XSV]
        ksv, kl, ps, pt = p[K_KSV], p[K_KSVL], p[K_PS], p[K_PT]
        xp = xs if xs > 0.0 else 0.0
        xn = -xs if xs < 0.0 else 0.0
        d1_p1 = (-ksv * xp * d_reg_sqrt(ps - p1, lam) - ksv * xn * d_reg_sqrt(p1 - pt, lam)
                 - 2.0 * kl)
        d2_p2 = (-ksv * xn * d_reg_sqrt(ps - p2, lam) - ksv * xp * d_reg_sqrt(p2 - pt, lam)
                 - 2.0 * kl)
        if xs > 0.0:
            d1_xs = ksv * reg_sqrt(ps - p1, lam)
            d2_xs = -ksv * reg_sqrt(p2 - pt, lam)
        elif xs < 0.0:
            d1_xs = ksv * reg_sqrt(p1 - pt, lam)
            d2_xs = -ksv * reg_sqrt(ps - p2, lam)
        else:  # the two sides' mean at the kink
            d1_xs = 0.5 * ksv * (reg_sqrt(ps - p1, lam) + reg_sqrt(p1 - pt, lam))
            d2_xs = -0.5 * ksv * (reg_sqrt(p2 - pt, lam) + reg_sqrt(ps - p2, lam))
        jac[L.OIL_L1, L.OIL_L1] = d1_p1 * p1_o
        jac[L.OIL_L1, L.X] = d1_p1 * p1_x
        jac[L.OIL_L1, L.XSV] = d1_xs
        jac[L.OIL_L2, L.OIL_L2] = d2_p2 * p2_o
        jac[L.OIL_L2, L.X] = d2_p2 * p2_x
        jac[L.OIL_L2, L.XSV] = d2_xs
        wsv = p[K_WSV]
        jac[L.XSV, L.VSV] = 1.0
        jac[L.VSV, L.XSV] = -wsv * wsv
        jac[L.VSV, L.VSV] = -2.0 * p[K_ZSV] * wsv

    # ---- mechanics
    v = y[L.V]
    ve = p[K_VEPS]
    sg = math.tanh(v / ve)
    dsg = (1.0 - sg * sg) / ve
    fcp, fcn, fs, vs = p[K_FCP], p[K_FCN], p[K_FS], p[K_VS]
    dfric = 0.5 * (fcp + fcn) * dsg + (fcp - fcn) * sg * dsg + p[K_FV]
    if fs != 0.0:
        e = math.exp(-(v / vs) * (v / vs))
        dfric += fs * (e * dsg - 2.0 * v / (vs * vs) * e * sg)
    kstop, cstop = p[K_KSTOP], p[K_CSTOP]
    dstop_x = dstop_v = 0.0
    if x > p[K_STROKE] or x < 0.0:
        dstop_x, dstop_v = -kstop, -cstop
    ap, aa = p[K_AP], p[K_AA]
    if force_given:
        m = p[K_MPIST]
        dacc_v = (-dfric + dstop_v) / m
        dacc_x = (dstop_x + ap * pp_x - aa * pr_x) / m
    else:
        m = p[K_MPIST] + p[K_MRIG]
        dfl = p[K_FCL] * dsg + p[K_FVL]
        dacc_v = (-dfric + dstop_v - dfl) / m
        dacc_x = (dstop_x + ap * pp_x - aa * pr_x + p[K_ALP] * p1_x - p[K_ALA] * p2_x) / m
        jac[L.V, L.OIL_L1] = p[K_ALP] * p1_o / m
        jac[L.V, L.OIL_L2] = -p[K_ALA] * p2_o / m
    jac[L.X, L.V] = 1.0
    jac[L.V, L.V] = dacc_v
    jac[L.V, L.X] = dacc_x
    jac[L.V, L.OIL_PIST] = ap * pp_o / m
    jac[L.V, L.OIL_ROD] = -aa * pr_o / m

    # ---- motor and pump shaft
    if speed_given:
        jac[L.OMEGA, L.OMEGA] = -1.0 / TAU_REPLAY
    else:
        w = y[L.OMEGA]
        dpp = pa - pb
        sgw = math.tanh(w)
        dsgw = 1.0 - sgw * sgw
        root = math.sqrt(dpp * dpp + 1e8)
        inertia = p[K_J]
        jac[L.OMEGA, L.OMEGA] = -(p[K_TC] * dsgw + p[K_TV] + p[K_TP] * root * dsgw) / inertia
        dt_dp = (p[K_DISP] + p[K_TP] * dpp / root * sgw) / inertia
        jac[L.OMEGA, L.OIL_A] = -dt_dp * pa_o
        jac[L.OMEGA, L.OIL_B] = dt_dp * pb_o


@njit(cache=True, inline="always", error_model="numpy")
def _hyd_row(jac: np.ndarray, row: int, d_pp: float, d_pr: float, d_pa: float, d_pb: float,
             d_pl: float, pp_o: float, pp_x: float, pr_o: float, pr_x: float, pa_o: float,
             pb_o: float, pl_o: float) -> None:
    """One hydraulic row: its slopes in the five EHA pressures, through the states."""
    jac[row, L.OIL_PIST] += d_pp * pp_o
    jac[row, L.OIL_ROD] += d_pr * pr_o
    jac[row, L.OIL_A] += d_pa * pa_o
    jac[row, L.OIL_B] += d_pb * pb_o
    jac[row, L.OIL_LP] += d_pl * pl_o
    jac[row, L.X] += d_pp * pp_x + d_pr * pr_x
