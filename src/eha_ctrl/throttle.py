"""Active throttling of the outflow LH valve (pump quadrants Q1/Q3) and the valve field.

Characteristic field: the current that makes an LH valve pass flow q [m^3/s] at a
pressure drop dp [Pa], from the valve's orifice law q = k*s*sqrt(dp) and its linear
current-to-opening map s = (i - i_crack)/(i_full - i_crack).

Objective: in a pump quadrant the pump feeds the *inflow* chamber; displacement control
holds only while that chamber stays above the accumulator (else the accumulator's check
valve feeds it past the pump and an assistive load runs away). The outflow valve is
throttled so that the inflow chamber stays ``inflow_margin`` above the accumulator.

- Feed-forward: in steady state p_load is fixed by the external force, so the drop the
  outflow valve must hold is known (a fixed drop, as in paper 002, is the special case of
  a constant p_load):

      Q1 (outflow rod):    dp_set = (p_acc + margin - p_load)/alpha - p_B
      Q3 (outflow piston): dp_set = p_load + alpha*(p_acc + margin) - p_A

  clamped to [dp_min, dp_max]; the field gives the current for (q, dp_set). p_load is
  filtered slowly here: p_load itself falls as the valve closes (the outflow chamber
  pressure rises), so a fast set-point would feed back positively through the field.
- Feedback: PI on the inflow-chamber pressure error e = p_acc + margin - p_inflow
  (e > 0: close; scaled by 1/alpha in Q1 and alpha in Q3 to outflow-chamber units) that
  corrects the *drop* command, dp_cmd = dp_set + kp*e + integral;
  the field turns dp_cmd into current, so the loop sees the valve linearised. Anti-windup
  by conditional integration: the integrator is frozen while dp_cmd is clamped, or the
  valve is already fully open, in the direction of the error.

Away from the boundary the field asks for more than full opening and the PI saturates:
the valve is fully open and no efficiency is spent. "Engaged" = metering below full.

>>> from eha_ctrl.params import load_params
>>> A = load_params().actuator
>>> round(field_current(A, 3.0e-4, 20e5), 3)    # 18 L/min at 20 bar
0.502
>>> field_current(A, 3.0e-4, 0.5e5) == A.lh_current_full   # needs more than full opening
True
"""

from __future__ import annotations

import math
from typing import NamedTuple

from eha_ctrl.params import Actuator, ControllerParams
from eha_ctrl.types import Q_Q1, Quadrant, new_record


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


class ThrottleState(NamedTuple):
    integ: float = 0.0  # PI integrator [A] (subtracted from the field current)
    engaged: bool = False
    p_load: float = 0.0  # slowly filtered load pressure of the set-point [Pa]
    primed: bool = False
    t_low: float = 0.0  # time the drop command has stayed at dp_min while engaged [s]


class ThrottleInputs(NamedTuple):
    quadrant: Quadrant  # Q1 or Q3 (the quadrant being metered)
    q_out: float  # flow through the outflow valve [m^3/s] (>= 0)
    p_load: float  # filtered load pressure [Pa]
    p_acc: float  # [Pa]
    p_inflow: float  # inflow chamber pressure [Pa] (piston in Q1, rod in Q3)
    p_port: float  # pump port of the outflow valve [Pa]


class ThrottleOutputs(NamedTuple):
    current: float  # [A]
    dp_set: float  # [Pa]
    engaged: bool


def dp_setpoint(params: ControllerParams, q: Quadrant, p_load: float, p_acc: float,
                p_port: float) -> float:
    """Throttle drop set-point [Pa] for quadrant q (Q1 or Q3), clamped."""
    tp, a = params.throttle, params.actuator
    p_in = p_acc + tp.inflow_margin
    if q == Q_Q1:
        dp = (p_in - p_load) / a.alpha - p_port
    else:
        dp = p_load + a.alpha * p_in - p_port
    return min(tp.dp_max, max(tp.dp_min, dp))


def step(
    state: ThrottleState, inp: ThrottleInputs, params: ControllerParams, dt: float
) -> tuple[ThrottleState, ThrottleOutputs, tuple[()]]:
    """One period of the throttle: field feed-forward + PI on the drop, anti-windup."""
    tp, a = params.throttle, params.actuator
    quadrant, q_out, p_load, p_acc, p_inflow, p_port = inp  # unpacked once: a local reads
    integ, engaged0, pl, primed, t_low = state  # in a fraction of a named field's time
    if primed:
        pl = pl + dt / (tp.load_filter_time + dt) * (p_load - pl)
    else:
        pl = p_load
    dp_set = dp_setpoint(params, quadrant, pl, p_acc, p_port)
    dp_open = (q_out / a.lh_k) ** 2  # drop of the fully open valve at this flow
    # error in outflow-chamber pressure units, so the loop gain is kp in Q1 and Q3 alike:
    # the outflow chamber moves the inflow one by alpha (Q1) or 1/alpha (Q3) in steady state
    e = p_acc + tp.inflow_margin - p_inflow  # > 0: inflow chamber too low -> close
    e = e / a.alpha if quadrant == Q_Q1 else e * a.alpha
    # gain schedule: at small flows the valve works near its cracking point, where the
    # rig's force loop and the spool lag make the full gain ring; scale down to one half
    g = q_out / tp.flow_ref
    g = 0.5 if g < 0.5 else (1.0 if g > 1.0 else g)
    kp, ki = tp.kp * g, tp.ki * g
    raw = dp_set + kp * e + integ
    lo = max(tp.dp_min, dp_open)
    if not ((raw >= tp.dp_max and e > 0.0) or (raw <= lo and e < 0.0)):
        integ += ki * e * dt
        raw = dp_set + kp * e + integ
    # the integrator never holds the command below "fully open" (no wind-up there)
    if raw < lo and integ < 0.0:
        integ = min(0.0, integ + (lo - raw))
    dp_cmd = min(tp.dp_max, max(tp.dp_min, raw))
    # engaged as soon as a drop above dp_min is needed; released (fully open) only after the
    # need has stayed below dp_min for release_time, so the valve does not chatter open/shut
    t_low = t_low + dt if raw <= tp.dp_min else 0.0
    engaged = raw > tp.dp_min or (engaged0 and t_low < tp.release_time)
    if engaged:
        u = max(tp.i_min, field_current(a, q_out, dp_cmd))
        engaged = u < a.lh_current_full - 1e-3
    else:
        u, integ, t_low = a.lh_current_full, 0.0, 0.0
    return (new_record(ThrottleState, (integ, engaged, pl, True, t_low)),
            new_record(ThrottleOutputs, (u, dp_cmd, engaged)), ())
