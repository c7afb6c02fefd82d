"""Operating boundaries of the four quadrants, derived from the actuator's physics.

All pressures are load pressures p_load = p_pist - alpha*p_rod [Pa] (paper 002, Fig. 2.2)
unless said otherwise; velocities [m/s], + = extending.

- friction: the load pressure that only overcomes seal friction, F_fric(v)/A_pist;
- accumulator: the inflow chamber cannot be pumped below the accumulator (plus the
  check-valve cracking), which bounds p_load from the chamber pressures;
- valve: the outflow LH valve, fully open, needs dp = (Q/k)^2 at the flow Q; with that
  drop the pump-mode quadrant (Q1/Q3) ends where the inflow chamber would fall below
  the accumulator, the motor-mode quadrant (Q2/Q4) where the pump's high port would
  fall below its low port;
- throttle: with the outflow valve throttled to a drop dp_thr the pump-mode quadrant
  reaches further; its limit depends on the accumulator pressure (min/max);
- power: the drive's shaft power limit at the pump's pressure, less the pump's friction
  torques, leakage and oil compression (what reaches the chamber).

>>> from eha_ctrl.params import load_params
>>> A = load_params().actuator
>>> round(valve_dp(A, 3.0e-4) / 1e5, 2)          # 18 L/min over a fully open LH valve
1.01
>>> round(p_bound_throttle(A, +0.1, 3e5, 20e5) / 1e5, 1)   # Q1, 20 bar throttle, 3 bar acc
-13.1
"""

from __future__ import annotations

import math

from eha_ctrl.params import Actuator


def friction_force(a: Actuator, v: float) -> float:
    """Nominal seal friction [N], opposing v [m/s]."""
    if v == 0.0:
        return 0.0
    return math.copysign(a.coulomb, v) + a.viscous * v


def p_bound_fric(a: Actuator, v: float) -> float:
    """p_load that only overcomes friction at v [Pa] (the zero-load line)."""
    return friction_force(a, v) / a.area_piston


def valve_dp(a: Actuator, q: float) -> float:
    """Pressure drop [Pa] over a fully open LH valve at flow q [m^3/s]."""
    return (q / a.lh_k) ** 2


def outflow_flow(a: Actuator, v: float) -> float:
    """Flow out of the shrinking chamber at v [m^3/s]: rod side extending, piston retracting."""
    return a.area_annulus * v if v >= 0.0 else -a.area_piston * v


def p_bound_acc(a: Actuator, v: float, p_acc: float) -> float:
    """p_load below (extending) / above (retracting) which the inflow chamber would
    have to fall under the accumulator pressure with the outflow chamber at p_acc."""
    p_in = p_acc - 2.0 * a.check_cracking
    if v >= 0.0:  # inflow piston, outflow rod at p_acc
        return p_in - a.alpha * p_acc
    return p_acc - a.alpha * p_in  # inflow rod, outflow piston at p_acc


def p_bound_valve(a: Actuator, v: float, p_acc: float) -> float:
    """Pump-mode limit with the outflow LH valve fully open at the flow of v [Pa]."""
    dp = valve_dp(a, outflow_flow(a, v))
    p_in = p_acc - 2.0 * a.check_cracking
    if v >= 0.0:  # Q1 ends below this
        return p_in - a.alpha * (p_acc + dp)
    return p_acc + dp - a.alpha * p_in  # Q3 ends above this


def p_bound_motor(a: Actuator, v: float, p_acc: float) -> float:
    """Motor-mode limit: the high pump port must stay above the low one [Pa].

    Q2 (extending) needs p_load below this; Q4 (retracting) above it.
    """
    dp = valve_dp(a, outflow_flow(a, v))
    if v >= 0.0:  # rod chamber -> LH_rod -> port B must exceed port A = p_acc
        return p_acc - a.alpha * (p_acc + dp)
    return p_acc + dp - a.alpha * p_acc


def p_bound_throttle(a: Actuator, v: float, p_acc: float, dp_thr: float) -> float:
    """Pump-mode limit with the outflow valve throttled to dp_thr [Pa]."""
    p_in = p_acc - 2.0 * a.check_cracking
    if v >= 0.0:
        return p_in - a.alpha * (p_acc + dp_thr)
    return p_acc + dp_thr - a.alpha * p_in


def p_bound_throttle_range(
    a: Actuator, v: float, p_acc_min: float, p_acc_max: float, dp_thr: float
) -> tuple[float, float]:
    """(min, max) of the throttle boundary over the accumulator's pressure range [Pa]."""
    b1 = p_bound_throttle(a, v, p_acc_min, dp_thr)
    b2 = p_bound_throttle(a, v, p_acc_max, dp_thr)
    return (min(b1, b2), max(b1, b2))


def pump_torque(a: Actuator, dp: float, w: float = 0.0) -> float:
    """Torque the pump needs against |dp| [N*m] at speed w [rad/s] (ideal + friction)."""
    dp = abs(dp)
    return (a.disp_rad * dp + a.pump_friction_torque + a.pump_pressure_torque * dp
            + a.pump_viscous_torque * abs(w))


def speed_max_power(a: Actuator, dp: float, margin: float, t0: float = -1.0) -> float:
    """Largest |omega| [rad/s] whose shaft power T(omega, dp)*omega stays within
    ``margin`` of the drive's power limit (and within its speed limit); ``t0`` is
    pump_torque(a, dp) if the caller has it (negative: computed here)."""
    p = margin * a.power_limit
    if t0 < 0.0:
        t0 = pump_torque(a, dp)
    tv = a.pump_viscous_torque
    if tv > 0.0:  # tv*w^2 + t0*w = p
        w = 2.0 * p / (t0 + math.sqrt(t0 * t0 + 4.0 * tv * p))
    elif t0 > 0.0:
        w = p / t0
    else:
        return a.max_speed_rad
    return w if w < a.max_speed_rad else a.max_speed_rad


def compression(a: Actuator, dp: float) -> float:
    """Volume delivered into the high-pressure side per volume displaced at the low side
    in pump mode, 1 - |dp|/B [-] (the oil is compressed by the pressure rise)."""
    c = 1.0 - abs(dp) / a.bulk_modulus
    return c if c > 0.5 else 0.5


def v_max_power(a: Actuator, area: float, dp_pump: float, margin: float,
                direction: int = 1, w: float = -1.0, leakage: float = -1.0) -> float:
    """Largest |v| [m/s] the drive's power and speed limits allow at pump dp [Pa] when the
    pump carries the flow of chamber area ``area`` [m^2], moving in ``direction`` (+1
    extending, -1 retracting).

    The shaft power covers the pump's friction torques; in pump mode (dp in the direction
    of motion) the internal leakage k*|dp| and the compression of the delivered oil are
    lost on the way to the chamber, in motor mode the leakage passes the unit besides its
    displacement (volumetric efficiency: divide in pump mode, multiply in motor mode).
    ``w``: speed_max_power(a, dp_pump, margin) if the caller has it (negative: computed).
    ``leakage``: the leakage coefficient [m^3/(s*Pa)] (negative: ``a.pump_leakage``).
    """
    if w < 0.0:
        w = speed_max_power(a, dp_pump, margin)
    leak = (leakage if leakage >= 0.0 else a.pump_leakage) * abs(dp_pump)
    if (dp_pump > 0.0) == (direction > 0) and dp_pump != 0.0:  # pump mode
        q = (a.disp_rad * w - leak) * compression(a, dp_pump)
    else:
        q = a.disp_rad * w + leak
    return q / area if q > 0.0 else 0.0
