"""Supervisor: input freshness, plausibility, limits and the latched HOLD.

A stream older than its age limit is *absent*: the supervisor raises its STALE fault and
the controller goes to HOLD (motor to zero speed, LH valves closed, Diff valves
de-energised). Pressure and accumulator limits are debounced. HOLD is latched: it is left
only on an explicit reset request while no cause is active. The stroke-end limit is not a
fault: the velocity request is ramped to zero over ``x_slow`` before either end.

>>> from eha_ctrl.params import load_params
>>> from eha_ctrl.types import Fault, Sensors, Request
>>> P = load_params()
>>> s = SupervisorState()
>>> sens = Sensors(20e5, 10e5, 20e5, 3e5, 3e5, 0.1, age_pressure=0.5)
>>> s, out, ev = step(s, SupervisorInputs(sens, Request(0.1), 0.0), P, 1e-3)
>>> out.hold, Fault(out.faults).name
(True, 'STALE_PRESSURE')
"""

from __future__ import annotations

import math
from typing import NamedTuple

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import NO_EVENTS, Event, Fault, Request, Sensors, new_record

# plain-int bits for the hot path (IntFlag arithmetic is slow); same values as Fault
_STALE_P, _STALE_X, _STALE_D = int(Fault.STALE_PRESSURE), int(Fault.STALE_POSITION), int(
    Fault.STALE_DRIVE)
_STALE_V, _STALE_R, _IMPL = int(Fault.STALE_VALVES), int(Fault.STALE_REQUEST), int(
    Fault.IMPLAUSIBLE)
_OVERP, _ACC_LO, _ACC_HI = int(Fault.OVERPRESSURE), int(Fault.ACC_LOW), int(Fault.ACC_HIGH)
_DRIVE, _TEMP = int(Fault.DRIVE_FAULT), int(Fault.OVERTEMPERATURE)
_VALVE = int(Fault.VALVE_FAULT)
_isfinite = math.isfinite


class SupervisorState(NamedTuple):
    hold: bool = False
    latched: int = 0  # causes seen since the last reset (Fault bits)
    t_over: float = 0.0  # time above p_max [s]
    t_acc_low: float = 0.0
    t_acc_high: float = 0.0
    p_last: tuple[float, ...] = ()  # last period's pressures (frozen-stream check)
    t_frozen: float = 0.0  # time all pressures have been bit-identical [s]
    t_open_pist: float = 0.0  # time the LH valve has been commanded open [s]
    t_open_rod: float = 0.0
    t_contra: float = 0.0  # time a port pressure has contradicted an open LH valve [s]
    x_last: float = math.nan  # last period's rod position [m]
    v_est: float = 0.0  # low-passed rod velocity [m/s]
    pdot_pist: float = 0.0  # low-passed chamber pressure rates [Pa/s]
    pdot_rod: float = 0.0


class SupervisorInputs(NamedTuple):
    sensors: Sensors
    request: Request
    t: float  # [s]
    extra: int = 0  # faults raised by other blocks this period (Fault bits)
    i_lh_pist: float = 0.0  # LH valve current commanded last period, low-passed [A]
    i_lh_rod: float = 0.0


class SupervisorOutputs(NamedTuple):
    hold: bool
    faults: int  # active now (Fault bits)
    v_limited: float  # request after the stroke-end limit [m/s]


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


def _latch(state: SupervisorState, f: int, reset: bool, t: float,
           ) -> tuple[bool, int, tuple[Event, ...]]:
    """(hold, latched causes, events): any cause holds; HOLD is left only on a reset
    request while no cause is active."""
    events = NO_EVENTS
    hold, latched = state.hold, state.latched
    if f and not hold:
        hold, latched = True, f
        events = (Event(t, "hold", f"HOLD: {Fault(f)!r}"),)
    elif hold:
        latched |= f
        if reset and not f:
            hold, latched = False, 0
            events = (Event(t, "reset", "HOLD left on reset"),)
    return hold, latched, events


def _bar(p: float) -> str:
    return f"{p / 1e5:.1f} bar"


def causes(f: int, s: Sensors, r: Request, params: ControllerParams, t_frozen: float = 0.0,
           t_contra: float = 0.0) -> str:
    """What each fault bit of ``f`` means, with the values measured (the HOLD event's
    text): e.g. ``OVERPRESSURE: p_rod 251.3 bar above 250.0 bar for 5 ms``."""
    sp = params.supervisor
    out = []
    ages = ((_STALE_P, "pressures", s.age_pressure, sp.age_pressure),
            (_STALE_X, "position", s.age_position, sp.age_position),
            (_STALE_D, "drive", s.age_drive, sp.age_drive),
            (_STALE_V, "valve driver", s.age_valves, sp.age_valves),
            (_STALE_R, "request", r.age, sp.age_request))
    for bit, what, age, limit in ages:
        if f & bit:
            out.append(f"{Fault(bit).name}: the {what} stream is {age * 1e3:.0f} ms old, "
                       f"its limit {limit * 1e3:.0f} ms")
    if f & _IMPL:
        named = {"p_pist": s.p_pist, "p_rod": s.p_rod, "p_A": s.p_a, "p_B": s.p_b,
                 "p_acc": s.p_acc}
        bad = [k for k, v in named.items() if not _isfinite(v)]
        if bad:
            why = f"{', '.join(bad)} not a number"
        elif not _isfinite(s.x):
            why = "the position is not a number"
        elif not _isfinite(r.v):
            why = "the velocity request is not a number"
        elif t_frozen > sp.frozen_time:
            why = (f"all five pressures bit-identical for {t_frozen * 1e3:.0f} ms (a live "
                   "stream of frozen values)")
        else:
            why = (f"a port pressure contradicts an open LH valve or a filling chamber for "
                   f"{t_contra * 1e3:.0f} ms (p_pist {_bar(s.p_pist)} / p_A {_bar(s.p_a)}, "
                   f"p_rod {_bar(s.p_rod)} / p_B {_bar(s.p_b)}, allowed "
                   f"{_bar(sp.dp_open_max)})")
        out.append(f"IMPLAUSIBLE: {why}")
    if f & _OVERP:
        name, p_hi = max((("p_pist", s.p_pist), ("p_rod", s.p_rod), ("p_A", s.p_a),
                          ("p_B", s.p_b)), key=lambda kv: kv[1])
        out.append(f"OVERPRESSURE: {name} {_bar(p_hi)} above {_bar(sp.p_max)} for "
                   f"{sp.p_max_time * 1e3:.0f} ms")
    if f & _ACC_LO:
        out.append(f"ACC_LOW: the accumulator at {_bar(s.p_acc)}, below {_bar(sp.p_acc_min)} "
                   f"for {sp.p_acc_time * 1e3:.0f} ms: the low-pressure side has lost its "
                   "feed (run down by the differential flow or a leak, or its precharge)")
    if f & _ACC_HI:
        out.append(f"ACC_HIGH: the accumulator at {_bar(s.p_acc)}, above "
                   f"{_bar(sp.p_acc_max)} for {sp.p_acc_time * 1e3:.0f} ms: over-filled")
    if f & _DRIVE:
        out.append(f"DRIVE_FAULT: the inverter reports state {s.inverter_state} "
                   f"({'timeout stop' if s.inverter_state == 2 else 'fault'})")
    if f & _VALVE:
        out.append("VALVE_FAULT: the valve driver reports a coil fault")
    if f & _TEMP:
        out.append(f"OVERTEMPERATURE: oil at {s.oil_temp - 273.15:.0f} °C, above "
                   f"{sp.t_oil_max - 273.15:.0f} °C")
    known = (_STALE_P | _STALE_X | _STALE_D | _STALE_V | _STALE_R | _IMPL | _OVERP | _ACC_LO
             | _ACC_HI | _DRIVE | _VALVE | _TEMP)
    if f & ~known:
        out.append(f"{Fault(f & ~known).name}: raised by its block (see its event)")
    return "; ".join(out)


def step(
    state: SupervisorState, inp: SupervisorInputs, params: ControllerParams, dt: float
) -> tuple[SupervisorState, SupervisorOutputs, tuple[Event, ...]]:
    """One period of the supervisor."""
    sp = params.supervisor
    # the records unpacked once: a local is read in a fraction of a named field's time
    s, r, t, f, i_lh_pist, i_lh_rod = inp
    (pp, pr, pa, pb, pacc, x, _, _, inverter_state, _, _, valve_fault, oil_temp,
     age_p, age_x, age_d, age_v) = s
    (_, _, t_over, t_lo, t_hi, p_last, t_frz, t_op, t_or, t_con, x_last, v_est, pd_p,
     pd_r) = state
    # the other blocks' faults and a STALE bit for every stream older than its limit
    f = int(f)
    if age_p > sp.age_pressure:
        f |= _STALE_P
    if age_x > sp.age_position:
        f |= _STALE_X
    if age_d > sp.age_drive:
        f |= _STALE_D
    if age_v > sp.age_valves:
        f |= _STALE_V
    if r.age > sp.age_request:
        f |= _STALE_R
    # an LH valve is taken as open once commanded at (nearly) full current for lh_open_time
    i_open = 0.9 * params.actuator.lh_current_full
    t_op = t_op + dt if i_lh_pist >= i_open else 0.0
    t_or = t_or + dt if i_lh_rod >= i_open else 0.0
    a_f = dt / (sp.v_filter + dt)
    x_ok = _isfinite(x)
    if x_ok and not f & _STALE_X:
        if _isfinite(x_last):
            v_est += a_f * ((x - x_last) / dt - v_est)
        x_last = x
    if not f & _STALE_P:
        if not (_isfinite(pp) and _isfinite(pr) and _isfinite(pa) and _isfinite(pb)
                and _isfinite(pacc)):
            f |= _IMPL
        else:
            pmax = max(pp, pr, pa, pb)
            t_over = t_over + dt if pmax > sp.p_max else 0.0
            t_lo = t_lo + dt if pacc < sp.p_acc_min else 0.0
            t_hi = t_hi + dt if pacc > sp.p_acc_max else 0.0
            if t_over > sp.p_max_time:
                f |= _OVERP
            if t_lo > sp.p_acc_time:
                f |= _ACC_LO
            if t_hi > sp.p_acc_time:
                f |= _ACC_HI
            # a live stream whose values never change: sensor noise makes bit-identical
            # samples of all five pressures over frozen_time improbable
            # (only periods with a new sample count: a late frame repeats its values)
            p_now = (pp, pr, pa, pb, pacc)
            if p_now != p_last:
                t_frz = 0.0
            elif age_p < dt:
                t_frz += dt
            if p_last:
                pd_p += a_f * ((pp - p_last[0]) / dt - pd_p)
                pd_r += a_f * ((pr - p_last[1]) / dt - pd_r)
            p_last = p_now
            if t_frz > sp.frozen_time:
                f |= _IMPL
            # an open LH valve joins chamber and port: a large difference is implausible;
            # a chamber that fills (expands, its pressure not falling as in decompression)
            # is fed from its port through the LH valve or its check valve, so its port
            # cannot be far below it
            dpp, dpr = pp - pa, pr - pb
            bad = ((t_op > sp.lh_open_time and abs(dpp) > sp.dp_open_max)
                   or (t_or > sp.lh_open_time and abs(dpr) > sp.dp_open_max)
                   or (v_est > sp.v_fill and pd_p > -sp.dp_fall and dpp > sp.dp_open_max)
                   or (v_est < -sp.v_fill and pd_r > -sp.dp_fall and dpr > sp.dp_open_max))
            t_con = t_con + dt if bad else 0.0
            if t_con > sp.dp_open_time:
                f |= _IMPL
    if not x_ok and not f & _STALE_X:
        f |= _IMPL
    if not f & _STALE_R and not _isfinite(r.v):
        f |= _IMPL
    if not f & _STALE_D and inverter_state >= 2:  # 2 timeout stop, 3 fault
        f |= _DRIVE
    if not f & _STALE_V and valve_fault:
        f |= _VALVE
    if oil_temp > sp.t_oil_max:  # NaN (not fitted) compares False
        f |= _TEMP
    hold, latched, events = _latch(state, f, r.reset, t)
    if events and hold:  # HOLD entered this period: why, with the values measured
        events = (Event(t, "hold", f"HOLD: {causes(f, s, r, params, t_frz, t_con)}"),)
    v = 0.0 if hold else stroke_limit(r.v, x, params)
    return (
        new_record(SupervisorState, (hold, latched, t_over, t_lo, t_hi, p_last, t_frz, t_op,
                                     t_or, t_con, x_last, v_est, pd_p, pd_r)),
        new_record(SupervisorOutputs, (hold, f, v)),
        events,
    )
