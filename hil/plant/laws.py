"""Component laws of the plant, compiled with numba.

Each law is a small pure function of pressures, openings or velocities. They
are the place to change physics: a friction variant, a leakage law, an
equation of state with entrained air. The right-hand side in
:mod:`hil.plant.rhs` only composes them.

All laws are smooth (or at least continuous) so that the implicit integrator's
Newton iteration converges: the square-root orifice law is regularised near
zero pressure drop, sign functions are tanh, ramps are softplus.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def reg_sqrt(dp: float, dp_lam: float) -> float:
    """sign(dp)*sqrt(|dp|), laminar (linear) below ~dp_lam: dp / (dp^2 + dp_lam^2)^(1/4)."""
    return dp / math.sqrt(math.sqrt(dp * dp + dp_lam * dp_lam))


@njit(cache=True, inline="always")
def orifice(k: float, opening: float, dp: float, dp_lam: float) -> float:
    """Turbulent orifice Q = k*opening*sqrt(dp) [m^3/s], regularised (k in m^3/(s*sqrt(Pa)))."""
    if opening == 0.0:
        return 0.0  # closed (most valves, most of the time): no square roots
    return k * opening * reg_sqrt(dp, dp_lam)


@njit(cache=True)
def valve_block_flow(
    k_lh: float, opening: float, leak: float, k_cv: float, crack: float, full: float,
    dp: float, dp_lam: float, c1: float, c2: float,
) -> tuple[float, float]:
    """(q_lh, q_cv) [m^3/s] from a valve-block port into a chamber through a hose.

    The load-holding valve (with poppet leakage) and its parallel check valve sit in the
    valve block; the hose to the chamber adds dp_pipe = c1*|q|^1.75 + c2*q^2 on their sum.
    Solves dp = dp_valves + dp_pipe(q_lh + q_cv) for the drop over the valves (monotone:
    bracketed Newton on the valve drop).
    """
    q_lh = orifice(k_lh, opening, dp, dp_lam) + leak * dp
    q_cv = check_valve(k_cv, crack, full, dp, dp_lam)
    if (c1 == 0.0 and c2 == 0.0) or dp == 0.0:
        return q_lh, q_cv
    lo, hi = (0.0, dp) if dp > 0.0 else (dp, 0.0)
    x = 0.5 * dp
    for _ in range(80):
        q_lh = k_lh * opening * reg_sqrt(x, dp_lam) + leak * x
        q_cv = check_valve(k_cv, crack, full, x, dp_lam)
        q = q_lh + q_cv
        aq = abs(q)
        pipe = c1 * aq**1.75 + c2 * aq * aq
        if q < 0.0:
            pipe = -pipe
        g = x + pipe - dp
        if g > 0.0:
            hi = x
        else:
            lo = x
        # secant-free Newton with a numerical slope of q(x)
        eps = 1e-6 * (abs(x) + dp_lam)
        q2 = (k_lh * opening * reg_sqrt(x + eps, dp_lam) + leak * (x + eps)
              + check_valve(k_cv, crack, full, x + eps, dp_lam))
        dq = (q2 - q) / eps
        dg = 1.0 + (1.75 * c1 * aq**0.75 + 2.0 * c2 * aq) * dq
        xn = x - g / dg
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-12 * abs(dp) + 1e-9:
            x = xn
            break
        x = xn
    q_lh = k_lh * opening * reg_sqrt(x, dp_lam) + leak * x
    q_cv = check_valve(k_cv, crack, full, x, dp_lam)
    return q_lh, q_cv


@njit(cache=True, inline="always")
def softplus(x: float, w: float) -> float:
    """Smooth max(x, 0) with transition width w."""
    z = x / w
    if z > 30.0:
        return x
    if z < -37.0:
        return 0.0  # below 1e-16*w: zero to the last bit of any sum it enters
    if z < -30.0:
        return w * math.exp(z)
    return w * math.log1p(math.exp(z))


@njit(cache=True, inline="always")
def check_valve(k: float, cracking: float, full_dp: float, dp: float, dp_lam: float) -> float:
    """Poppet check valve, flow in the forward direction only (dp = p_in - p_out) [m^3/s].

    The opening rises from 0 at the cracking pressure to 1 at cracking + full_dp.
    """
    op = softplus(dp - cracking, 0.1 * full_dp) / full_dp
    if op > 1.0:
        op = 1.0
    return orifice(k, op, dp, dp_lam)


@njit(cache=True, inline="always")
def relief(gradient: float, setting: float, dp: float) -> float:
    """Pressure relief valve, proportional above its setting [m^3/s] (0.1 bar transition)."""
    return gradient * softplus(dp - setting, 1e4)


@njit(cache=True, inline="always")
def friction_force(
    v: float, fc_pos: float, fc_neg: float, fs: float, vs: float, fv: float, sg: float
) -> float:
    """Seal friction [N]: asymmetric Coulomb + Stribeck bump + viscous; ``sg`` is the
    smooth sign of v, tanh(v/v_eps), which the caller shares with the rig's friction."""
    coulomb = 0.5 * (fc_pos + fc_neg) * sg + 0.5 * (fc_pos - fc_neg) * sg * sg
    stribeck = fs * math.exp(-(v / vs) * (v / vs)) * sg
    return coulomb + stribeck + fv * v


@njit(cache=True, inline="always")
def pump_torque(w: float, dp: float, per_rad: float, tc: float, tv: float,
                tp: float) -> tuple[float, float]:
    """(torque on the pump shaft [N*m], its friction part) at speed ``w`` [rad/s] and
    port pressure difference ``dp`` = p_A - p_B [Pa]: the displacement per radian
    ``per_rad`` [m^3/rad] times dp, plus Coulomb ``tc`` [N*m] (smooth sign, tanh(w/1
    rad/s)), viscous ``tv`` [N*m*s/rad] and pressure-dependent ``tp`` [N*m/Pa] friction.
    Written with numpy's functions, it also takes arrays (``pump_torque.py_func``)."""
    sgw = np.tanh(w / 1.0)
    t_fric = tc * sgw + tv * w + tp * np.sqrt(dp * dp + 1e8) * sgw
    return per_rad * dp + t_fric, t_fric


@njit(cache=True, inline="always")
def motor_loss(torque: float, speed: float, k_copper: float, k_speed: float, idle: float) -> float:
    """Motor and inverter loss [W] while enabled: copper k*T^2 + k*|w| + a constant idle loss.

    ``torque`` [N*m], ``speed`` [rad/s], ``k_copper`` [W/(N*m)^2], ``k_speed`` [W*s/rad],
    ``idle`` [W].
    """
    return k_copper * torque * torque + k_speed * abs(speed) + idle


@njit(cache=True)
def liquid_pressure(
    oil: float,
    volume: float,
    bulk: float,
    p_ref: float,
    air: float,
    n_air: float,
    p_cav: float,
    p_vap: float,
) -> float:
    """Absolute pressure [Pa] of ``oil`` [m^3 at p_ref] filling ``volume`` [m^3].

    Equation of state in terms of the log fill ratio lr = ln(oil/volume):
    liquid lr = (p - p_ref)/B + air*(1 - (p_ref/p)^(1/n)) (entrained air as a
    polytropic gas). Below ``p_cav`` the law blends smoothly (continuous value
    and slope) into vaporous cavitation: p -> p_vap as the fill ratio drops,
    so pressure never falls below the vapour pressure and oil is conserved.
    """
    lr = math.log(oil / volume)
    # lr at the cavitation knee
    if air > 0.0:
        lr_cav = (p_cav - p_ref) / bulk + air * (1.0 - (p_ref / p_cav) ** (1.0 / n_air))
        slope_cav = 1.0 / bulk + air / (n_air * p_cav) * (p_ref / p_cav) ** (1.0 / n_air)
    else:
        lr_cav = (p_cav - p_ref) / bulk
        slope_cav = 1.0 / bulk
    if lr < lr_cav:
        span = p_cav - p_vap
        return p_vap + span * math.exp((lr - lr_cav) / (slope_cav * span))
    if air <= 0.0:
        return p_ref + bulk * lr
    # Newton on g(p) = lr(p) - lr, monotone increasing, start from the liquid guess
    p = p_ref + bulk * lr
    if p < p_cav:
        p = p_cav
    for _ in range(50):
        q = (p_ref / p) ** (1.0 / n_air)
        g = (p - p_ref) / bulk + air * (1.0 - q) - lr
        dg = 1.0 / bulk + air * q / (n_air * p)
        step = g / dg
        p_new = p - step
        if p_new < 0.5 * p:
            p_new = 0.5 * p
        if abs(p_new - p) <= 1e-13 * p:
            return p_new
        p = p_new
    return p


@njit(cache=True)
def liquid_energy(oil: float, volume: float, p: float, bulk: float, p_ref: float) -> float:
    """Compression energy stored in a liquid volume [J] (small-strain estimate)."""
    dp = p - p_ref
    return volume * dp * dp / (2.0 * bulk)


@njit(cache=True)
def gas_pressure(
    oil: float,
    gas_volume: float,
    p0: float,
    n: float,
    line_volume: float,
    bulk: float,
    p_cav: float,
    p_vap: float,
) -> float:
    """Low-pressure node [Pa]: a gas accumulator holding ``oil`` [m^3] above its precharge.

    With oil <= 0 the bladder is empty and the oil in the lines decompresses
    (liquid law referenced to the precharge, with its cavitation tail).
    """
    if oil >= 0.0:
        vg = gas_volume - oil
        if vg < 1e-3 * gas_volume:
            vg = 1e-3 * gas_volume
        return p0 * (gas_volume / vg) ** n
    filled = line_volume + oil
    if filled < 1e-9 * line_volume:
        filled = 1e-9 * line_volume
    return liquid_pressure(filled, line_volume, bulk, p0, 0.0, 1.4, p_cav, p_vap)


@njit(cache=True)
def gas_energy(oil: float, gas_volume: float, p0: float, n: float) -> float:
    """Energy stored in the gas [J] relative to the precharged state: int p dV."""
    if oil <= 0.0:
        return 0.0
    vg = gas_volume - oil
    if n == 1.0:
        return p0 * gas_volume * math.log(gas_volume / vg)
    return p0 * gas_volume / (n - 1.0) * ((gas_volume / vg) ** (n - 1.0) - 1.0)
