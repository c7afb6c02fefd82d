"""Active throttling of the outflow LH valve (pump quadrants Q1/Q3) and the valve field.

Characteristic field: the current that makes an LH valve pass flow q [m^3/s] at a
pressure drop dp [Pa], from the valve's orifice law q = k*s*sqrt(dp) and its linear
current-to-opening map s = (i - i_crack)/(i_full - i_crack).

Set-point: the outflow valve is throttled so that the *inflow* chamber (fed by the pump)
stays ``inflow_margin`` above the accumulator, which keeps displacement control. In steady
state p_load is fixed by the external force, so the outflow chamber pressure this needs is
known; the drop over the valve is that minus the port pressure:

    Q1 (outflow rod):    dp_set = (p_acc + margin - p_load)/alpha - p_B
    Q3 (outflow piston): dp_set = p_load + alpha*(p_acc + margin) - p_A

clamped to [dp_min, dp_max]. A fixed drop (paper 002) is the special case of a constant
p_load. Where the fully open valve already gives more than dp_set the throttle is not
engaged and the valve is fully open: no efficiency is spent away from the boundary.

PI on the drop error with conditional-integration anti-windup: the integrator is frozen
while the output is saturated in the direction of the error.

>>> from eha_ctrl.params import load_params
>>> A = load_params().actuator
>>> round(field_current(A, 3.0e-4, 20e5), 3)    # 18 L/min at 20 bar
0.502
>>> field_current(A, 3.0e-4, 0.5e5) == A.lh_current_full   # needs more than full opening
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from eha_ctrl.params import Actuator, ControllerParams
from eha_ctrl.types import Quadrant


def field_opening(a: Actuator, q: float, dp: float) -> float:
    """Opening [0, 1] that passes q [m^3/s] at drop dp [Pa]; 1 if more would be needed."""
    if q <= 0.0:
        return 0.0
    if dp <= 0.0:
        return 1.0
    s = q / (a.lh_k * math.sqrt(dp))
    return 1.0 if s > 1.0 else s


def field_current(a: Actuator, q: float, dp: float) -> float:
    """Current [A] of the characteristic field (crack current for q <= 0)."""
    s = field_opening(a, q, dp)
    return a.lh_current_crack + s * (a.lh_current_full - a.lh_current_crack)


@dataclass(frozen=True, slots=True)
class ThrottleState:
    integ: float = 0.0  # PI integrator [A] (subtracted from the field current)
    engaged: bool = False


@dataclass(frozen=True, slots=True)
class ThrottleInputs:
    quadrant: Quadrant  # Q1 or Q3 (the quadrant being metered)
    q_out: float  # flow through the outflow valve [m^3/s] (>= 0)
    p_load: float  # filtered load pressure [Pa]
    p_acc: float  # [Pa]
    p_chamber: float  # outflow chamber pressure [Pa]
    p_port: float  # its pump port [Pa]


@dataclass(frozen=True, slots=True)
class ThrottleOutputs:
    current: float  # [A]
    dp_set: float  # [Pa]
    engaged: bool


def dp_setpoint(params: ControllerParams, q: Quadrant, p_load: float, p_acc: float,
                p_port: float) -> float:
    """Throttle drop set-point [Pa] for quadrant q (Q1 or Q3), clamped."""
    tp, a = params.throttle, params.actuator
    p_in = p_acc + tp.inflow_margin
    if q == Quadrant.Q1:
        dp = (p_in - p_load) / a.alpha - p_port
    else:
        dp = p_load + a.alpha * p_in - p_port
    return min(tp.dp_max, max(tp.dp_min, dp))


def step(
    state: ThrottleState, inp: ThrottleInputs, params: ControllerParams, dt: float
) -> tuple[ThrottleState, ThrottleOutputs, tuple[()]]:
    """One period of the throttle: field feed-forward + PI with anti-windup."""
    tp, a = params.throttle, params.actuator
    dp_set = dp_setpoint(params, inp.quadrant, inp.p_load, inp.p_acc, inp.p_port)
    dp_open = (inp.q_out / a.lh_k) ** 2
    # hysteresis: engage above dp_open + margin, release below dp_open - margin
    band = -tp.engage_margin if state.engaged else tp.engage_margin
    engaged = dp_set > dp_open + band
    i_hi = a.lh_current_full
    if not engaged:
        return ThrottleState(0.0, False), ThrottleOutputs(i_hi, dp_set, False), ()
    i_ff = field_current(a, inp.q_out, dp_set)
    e = dp_set - (inp.p_chamber - inp.p_port)  # > 0: too little drop -> close (less current)
    integ = state.integ
    u = i_ff - tp.kp * e - integ
    sat_hi = u >= i_hi and e < 0.0
    sat_lo = u <= tp.i_min and e > 0.0
    if not (sat_hi or sat_lo):
        integ += tp.ki * e * dt
    u = i_ff - tp.kp * e - integ
    u = min(i_hi, max(tp.i_min, u))
    return ThrottleState(integ, True), ThrottleOutputs(u, dp_set, True), ()
