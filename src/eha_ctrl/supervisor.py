"""Supervisor: input freshness, plausibility, limits and the latched HOLD.

A stream older than its age limit is *absent*: the supervisor raises its STALE fault and
the controller goes to HOLD (motor to zero speed, LH valves closed, Diff valves
de-energised). Pressure and accumulator limits are debounced. HOLD is latched: it is left
only on an explicit reset request while no cause is active. The stroke-end limit is not a
fault: the velocity request is ramped to zero over ``x_slow`` before either end.

>>> from eha_ctrl.params import load_params
>>> from eha_ctrl.types import Sensors, Request
>>> P = load_params()
>>> s = SupervisorState()
>>> sens = Sensors(20e5, 10e5, 20e5, 3e5, 3e5, 0.1, age_pressure=0.5)
>>> s, out, ev = step(s, SupervisorInputs(sens, Request(0.1), 0.0), P, 1e-3)
>>> out.hold, out.faults.name
(True, 'STALE_PRESSURE')
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import NO_EVENTS, Event, Fault, Request, Sensors


@dataclass(frozen=True, slots=True)
class SupervisorState:
    hold: bool = False
    latched: Fault = Fault.NONE  # causes seen since the last reset
    t_over: float = 0.0  # time above p_max [s]
    t_acc_low: float = 0.0
    t_acc_high: float = 0.0


@dataclass(frozen=True, slots=True)
class SupervisorInputs:
    sensors: Sensors
    request: Request
    t: float  # [s]
    extra: Fault = Fault.NONE  # faults raised by other blocks this period


@dataclass(frozen=True, slots=True)
class SupervisorOutputs:
    hold: bool
    faults: Fault  # active now
    v_limited: float  # request after the stroke-end limit [m/s]


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def stroke_limit(v: float, x: float, params: ControllerParams) -> float:
    """Velocity [m/s] ramped to 0 over x_slow before the stroke ends."""
    sp = params.supervisor
    if v > 0.0:
        room = sp.x_max - x
    elif v < 0.0:
        room = x - sp.x_min
    else:
        return 0.0
    if room <= 0.0:
        return 0.0
    if room < sp.x_slow:
        return v * room / sp.x_slow
    return v


def step(
    state: SupervisorState, inp: SupervisorInputs, params: ControllerParams, dt: float
) -> tuple[SupervisorState, SupervisorOutputs, tuple[Event, ...]]:
    """One period of the supervisor."""
    sp = params.supervisor
    s, r = inp.sensors, inp.request
    f = inp.extra
    if s.age_pressure > sp.age_pressure:
        f |= Fault.STALE_PRESSURE
    if s.age_position > sp.age_position:
        f |= Fault.STALE_POSITION
    if s.age_drive > sp.age_drive:
        f |= Fault.STALE_DRIVE
    if s.age_valves > sp.age_valves:
        f |= Fault.STALE_VALVES
    if r.age > sp.age_request:
        f |= Fault.STALE_REQUEST
    t_over, t_lo, t_hi = state.t_over, state.t_acc_low, state.t_acc_high
    if not (f & Fault.STALE_PRESSURE):
        if not _finite(s.p_pist, s.p_rod, s.p_a, s.p_b, s.p_acc):
            f |= Fault.IMPLAUSIBLE
        else:
            pmax = max(s.p_pist, s.p_rod, s.p_a, s.p_b)
            t_over = t_over + dt if pmax > sp.p_max else 0.0
            t_lo = t_lo + dt if s.p_acc < sp.p_acc_min else 0.0
            t_hi = t_hi + dt if s.p_acc > sp.p_acc_max else 0.0
            if t_over > sp.p_max_time:
                f |= Fault.OVERPRESSURE
            if t_lo > sp.p_acc_time:
                f |= Fault.ACC_LOW
            if t_hi > sp.p_acc_time:
                f |= Fault.ACC_HIGH
    if not (f & Fault.STALE_POSITION) and not _finite(s.x):
        f |= Fault.IMPLAUSIBLE
    if not (f & Fault.STALE_REQUEST) and not _finite(r.v):
        f |= Fault.IMPLAUSIBLE
    if not (f & Fault.STALE_DRIVE) and s.inverter_state == 2:
        f |= Fault.DRIVE_FAULT
    if math.isfinite(s.oil_temp) and s.oil_temp > sp.t_oil_max:
        f |= Fault.OVERTEMPERATURE
    events = NO_EVENTS
    hold, latched = state.hold, state.latched
    if f and not hold:
        hold, latched = True, f
        events = (Event(inp.t, "hold", f"HOLD: {f!r}"),)
    elif hold:
        latched |= f
        if r.reset and not f:
            hold, latched = False, Fault.NONE
            events = (Event(inp.t, "reset", "HOLD left on reset"),)
    v = 0.0 if hold else stroke_limit(r.v, s.x, params)
    return (
        SupervisorState(hold, latched, t_over, t_lo, t_hi),
        SupervisorOutputs(hold, f, v),
        events,
    )
