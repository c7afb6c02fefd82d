"""Valve/motor synchroniser: owns the valve states and the motor mode during a switch.

Valve table per quadrant (outflow valve meters or is open, inflow goes through the check
valve in parallel to the inflow LH valve, the Diff valve on the low-pressure side is open):

=====  ==========  ==========  =========  ========  =============================
quad   LH_pist     LH_rod      Diff_pist  Diff_rod  pump
=====  ==========  ==========  =========  ========  =============================
Q1     closed      METER       -          open      pump, A_pist*v, A high
Q2     open        OPEN        open       -         motor, A_ann*v, B high
Q3     METER       closed      open       -         pump, A_ann*v, B high
Q4     OPEN        open        -          open      motor, A_pist*v, A high
=====  ==========  ==========  =========  ========  =============================

In the pump quadrants the LH valve of the loaded (inflow) chamber stays closed: the check
valve carries the flow and the load stays held if the pump stops. Below
``anticipate_velocity`` an *unloaded* inflow valve is opened in advance, so that a
reversal at low load (Q1 -> Q3) needs no valve to open at v = 0.

A switch runs a chain of timed phases; the new quadrant is live only at its end:

- rest switches (start from standstill, and the ``rest_transitions``, by default
  Q1->Q4, Q3->Q2, Q3->Q1) hold the motor at v = 0:
  BREAK (old Diff closes) -> PREPRESS (pump port to the chamber pressure, if an LH valve
  must open on a loaded chamber) -> OPENING (peak current) -> MAKE (new Diff opens) -> LIVE;
- smooth reversals (Q1->Q3, Q2->Q3, Q4->Q1): the motor follows the request throughout,
  unloaded valves open at once, BREAK -> MAKE -> LIVE;
- force switches in one direction, pump -> motor (Q1->Q2, Q3->Q4): the outflow valve
  meters by the field at the measured drop (the load is decoupled from the pump while
  the Diff valves swap), BREAK -> MAKE -> OPENING -> LIVE;
- motor -> pump (Q2->Q1, Q4->Q3): the outflow valve first moves to the throttle opening
  of the target (PRESET), then BREAK -> MAKE -> LIVE.

Diff valves always break before they make: both are never commanded open together.
A phase that does not finish within ``prepress_timeout`` falls back to HOLD
(SYNC_TIMEOUT). Every phase change is a row of :data:`TRANSITIONS`, an ordered table of
guarded transitions (from phases, guard, action), first match wins: the supervisor's
HOLD and its release, the start of a switch from IDLE or LIVE, each step of a switch's
chain and the timeout. A period in which no row fires only ages the state's timers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from eha_ctrl.params import ControllerParams
from eha_ctrl.speed_lead import early_switches, speed_lead_for
from eha_ctrl.types import (
    M_FOLLOW,
    M_PREPRESS,
    M_RUNDOWN,
    M_ZERO,
    NO_EVENTS,
    P_BREAK,
    P_CLOSING,
    P_HOLD,
    P_IDLE,
    P_LIVE,
    P_MAKE,
    P_OPENING,
    P_PREPRESS,
    P_PRESET,
    Q_NONE,
    Q_Q1,
    Q_Q3,
    V_CLOSED,
    V_FIELD,
    V_OPEN,
    V_PRESET,
    Event,
    Fault,
    Motor,
    Phase,
    Quadrant,
    Sensors,
    Valve,
    new_record,
)
from eha_ctrl.valve_table import (
    TABLE,
    ValveSet,
    direction,
    is_pump,
    loaded,
    may_open,
    prepressed,
)

__all__ = [
    "TABLE", "TRANSITIONS", "Kind", "SyncInputs", "SyncOutputs", "SyncState", "Transition",
    "ValveSet", "direction", "is_pump", "kind_of", "loaded", "may_open", "prepressed",
    "speed_lead_for", "step", "transition",
]

C, O = V_CLOSED, V_OPEN  # short names for the valve modes


class Kind:
    """Kinds of switch (how the chain runs)."""

    REST = 0
    SMOOTH = 1
    TO_MOTOR = 2  # Q1->Q2, Q3->Q4
    TO_PUMP = 3  # Q2->Q1, Q4->Q3
    STOP = 4


class SyncState(NamedTuple):
    phase: Phase = P_IDLE
    live: Quadrant = Q_NONE  # in force
    target: Quadrant = Q_NONE  # being entered (== live when settled)
    kind: int = Kind.REST
    t_phase: float = 0.0  # [s]
    lhp: Valve = V_CLOSED  # commanded modes
    lhr: Valve = V_CLOSED
    diff_pist: bool = False
    diff_rod: bool = False
    t_lhp: float = 1e9  # time since LH_pist was commanded open from closed [s]
    t_lhr: float = 1e9
    t_switch: float = 0.0  # time since the switch began [s]
    held: bool = False  # in HOLD, the supervisor's hold has been seen (leave when it clears)


class SyncInputs(NamedTuple):
    requested: Quadrant
    v_req: float  # [m/s]
    sensors: Sensors
    hold: bool
    t: float  # [s]


class SyncOutputs(NamedTuple):
    live: Quadrant
    phase: Phase
    lhp: Valve
    lhr: Valve
    peak_pist: bool  # LH_pist in its peak-current window
    peak_rod: bool
    diff_pist: bool
    diff_rod: bool
    motor: Motor
    motor_quadrant: Quadrant  # whose area formula the speed uses
    v_motor: float  # [m/s]; RUNDOWN: the fraction of the make-up left [-]
    prepress_port_a: bool
    p_target: float  # [Pa] PREPRESS target
    meter_quadrant: Quadrant  # which pump quadrant's throttle set-point METER/PRESET use
    fault: int  # Fault bits raised here (SYNC_TIMEOUT)


def kind_of(a: Quadrant, b: Quadrant, params: ControllerParams) -> int:
    if b == Q_NONE:
        return Kind.STOP
    if params.sync.rests(a, b):
        return Kind.REST
    if direction(a) == direction(b):
        return Kind.TO_MOTOR if is_pump(a) else Kind.TO_PUMP
    return Kind.SMOOTH


def _needs_prepress(st: SyncState, s: Sensors, params: ControllerParams) -> int:
    """0: none; 1: LH_pist (port A); 2: LH_rod (port B) must open on a loaded chamber."""
    to = TABLE[st.target]
    if st.lhp == C and to.lh_pist != C and not may_open(s, True, params):
        return 1
    if st.lhr == C and to.lh_rod != C and not may_open(s, False, params):
        return 2
    return 0


# ---------------------------------------------------------------- the phase table
Guard = Callable[[SyncState, SyncInputs, ControllerParams], bool]


def _diff_closed(st: SyncState, i: SyncInputs, p: ControllerParams) -> bool:
    a = p.actuator
    return (st.t_phase >= a.diff_switch_time + p.sync.diff_margin
            and not i.sensors.diff_pist_fb and not i.sensors.diff_rod_fb)


def _diff_made(st: SyncState, i: SyncInputs, p: ControllerParams) -> bool:
    to = TABLE[st.target]
    s = i.sensors
    return (st.t_phase >= p.actuator.diff_switch_time + p.sync.diff_margin
            and s.diff_pist_fb == to.diff_pist and s.diff_rod_fb == to.diff_rod)


def _opened(st: SyncState, i: SyncInputs, p: ControllerParams) -> bool:
    done = st.t_phase >= p.sync.peak_time + p.sync.open_time
    if st.kind == Kind.REST and st.live != Q_NONE:  # reversal: rest at least rest_time
        return done and st.t_switch >= p.sync.rest_time
    return done


def _diff_changes(st: SyncState) -> bool:
    to = TABLE[st.target]
    return st.diff_pist != to.diff_pist or st.diff_rod != to.diff_rod


def _rest_after_break(st: SyncState, i: SyncInputs, p: ControllerParams) -> Phase:
    return P_PREPRESS if _needs_prepress(st, i.sensors, p) else P_OPENING


def _after_opening(st: SyncState) -> Phase:
    if st.kind == Kind.REST and _diff_changes(st):
        return P_MAKE
    return P_LIVE


def _begin(st: SyncState, target: Quadrant, i: SyncInputs, p: ControllerParams) -> SyncState:
    """Start a switch from st.live to target: the first phase of its chain."""
    k = kind_of(st.live, target, p)
    if k == Kind.STOP:
        return _replace(st, phase=P_CLOSING, target=Q_NONE, kind=k, t_phase=0.0)
    st = _replace(st, target=target, kind=k, t_phase=0.0, t_switch=0.0)
    if k == Kind.SMOOTH and _needs_prepress(st, i.sensors, p):
        st = _replace(st, kind=Kind.REST)  # a loaded valve must open: rest, for safety
        k = Kind.REST
    if k == Kind.TO_PUMP:
        first = P_PRESET
    elif _diff_changes(st) and (st.diff_pist or st.diff_rod):
        first = P_BREAK
    elif k == Kind.REST:
        first = _rest_after_break(st, i, p)
    elif k == Kind.TO_MOTOR:
        first = P_MAKE if _diff_changes(st) else P_OPENING
    else:
        first = P_MAKE if _diff_changes(st) else P_LIVE
    if first == P_LIVE:
        return _replace(st, phase=first, live=target)
    return _replace(st, phase=first)


def _replace(st: SyncState, **kw: Any) -> SyncState:
    return st._replace(**kw)


# ---------------------------------------------------------------- the transition table
Outcome = tuple[SyncState, int, tuple[Event, ...]]  # (new state, Fault bits, events)
Action = Callable[[SyncState, SyncInputs, ControllerParams], Outcome]


class Transition(NamedTuple):
    """One row of :data:`TRANSITIONS`: from any of ``phases``, if ``guard``, do ``action``."""

    phases: frozenset[Phase]
    guard: Guard
    action: Action


def _to_hold(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
    """The supervisor holds: everything to the safe state (its hold seen)."""
    return (_replace(st, phase=P_HOLD, live=Q_NONE, target=Q_NONE, t_phase=0.0, held=True),
            0, NO_EVENTS)


def _released(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
    """The supervisor held and has released (reset): start again at rest."""
    return _replace(st, phase=P_IDLE, t_phase=0.0, held=False), 0, NO_EVENTS


def _switch(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
    """A new quadrant is requested: begin its switch."""
    return _begin(st, i.requested, i, p), 0, NO_EVENTS


def _enter(nxt: Callable[[SyncState, SyncInputs, ControllerParams], Phase]) -> Action:
    """The action of a chain step: enter the phase ``nxt`` gives (LIVE: the target is
    live; IDLE: none is)."""
    def act(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
        new = nxt(st, i, p)
        if new == P_LIVE:
            return _replace(st, phase=P_LIVE, live=st.target, t_phase=0.0), 0, NO_EVENTS
        if new == P_IDLE:
            return _replace(st, phase=P_IDLE, live=Q_NONE, t_phase=0.0), 0, NO_EVENTS
        return _replace(st, phase=new, t_phase=0.0), 0, NO_EVENTS
    return act


def _timed_out(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
    """A phase of the chain took longer than ``prepress_timeout``: HOLD (SYNC_TIMEOUT),
    left once the supervisor has held on the fault and been reset."""
    ev = Event(i.t, "sync_timeout", f"{st.phase.name} of {st.live.name} -> {st.target.name} "
               f"not done after {p.sync.prepress_timeout} s")
    return (_replace(st, phase=P_HOLD, live=Q_NONE, target=Q_NONE, t_phase=0.0, held=False),
            int(Fault.SYNC_TIMEOUT), (ev,))


def _after_preset(st: SyncState, i: SyncInputs, p: ControllerParams) -> Phase:
    return P_BREAK if _diff_changes(st) else P_LIVE


def _after_break(st: SyncState, i: SyncInputs, p: ControllerParams) -> Phase:
    return _rest_after_break(st, i, p) if st.kind == Kind.REST else P_MAKE


def _after_make(st: SyncState, i: SyncInputs, p: ControllerParams) -> Phase:
    return P_OPENING if st.kind == Kind.TO_MOTOR else P_LIVE


def _one(ph: Phase) -> frozenset[Phase]:
    return frozenset({ph})


TRANSIENT = frozenset({P_PRESET, P_BREAK, P_PREPRESS, P_OPENING, P_MAKE})

#: (from phases, guard, action); the rows of the state's phase are tried in order, the
#: first whose guard holds fires (at most one per period)
TRANSITIONS: tuple[Transition, ...] = (
    Transition(frozenset(Phase) - {P_HOLD}, lambda st, i, p: i.hold, _to_hold),
    Transition(_one(P_HOLD), lambda st, i, p: i.hold and not st.held, _to_hold),
    Transition(_one(P_HOLD), lambda st, i, p: st.held and not i.hold, _released),
    Transition(_one(P_IDLE), lambda st, i, p: i.requested != Q_NONE, _switch),
    Transition(_one(P_LIVE), lambda st, i, p: i.requested != st.live, _switch),
    Transition(_one(P_PRESET), lambda st, i, p: st.t_phase >= p.sync.preset_time,
               _enter(_after_preset)),
    Transition(_one(P_BREAK), _diff_closed, _enter(_after_break)),
    Transition(_one(P_PREPRESS), lambda st, i, p: _needs_prepress(st, i.sensors, p) == 0,
               _enter(lambda st, i, p: P_OPENING)),
    Transition(_one(P_OPENING), _opened, _enter(lambda st, i, p: _after_opening(st))),
    Transition(_one(P_MAKE), _diff_made, _enter(_after_make)),
    Transition(_one(P_CLOSING),
               lambda st, i, p: st.t_phase >= p.sync.close_time + p.sync.rundown_time,
               _enter(lambda st, i, p: P_IDLE)),
    Transition(TRANSIENT, lambda st, i, p: st.t_phase > p.sync.prepress_timeout, _timed_out),
)

#: the rows of :data:`TRANSITIONS` per phase, in table order (indexed by the phase's
#: value: an Enum member hashes slowly, a tuple index is quick)
ROWS: tuple[tuple[Transition, ...], ...] = tuple(
    tuple(r for r in TRANSITIONS if ph in r.phases) for ph in sorted(Phase))
#: whether a phase is TRANSIENT, by its value
_IS_TRANSIENT: tuple[bool, ...] = tuple(ph in TRANSIENT for ph in sorted(Phase))
assert [int(ph) for ph in sorted(Phase)] == list(range(len(Phase)))


def transition(st: SyncState, i: SyncInputs, p: ControllerParams) -> Outcome:
    """The first row of the phase's rows whose guard holds, applied; else the state as is."""
    for row in ROWS[st.phase]:
        if row.guard(st, i, p):
            return row.action(st, i, p)
    return st, 0, NO_EVENTS


# ---------------------------------------------------------------- valve commands
def _lh_modes(st: SyncState, i: SyncInputs, p: ControllerParams) -> tuple[Valve, Valve]:
    """Commanded LH modes for the state's phase (before the opening interlock)."""
    ph = st.phase
    s = i.sensors
    if ph == P_CLOSING:
        return _closing_lh(st, i, p)
    if ph in (P_IDLE, P_HOLD):
        return C, C
    if ph == P_LIVE:
        row = TABLE[st.live]
        lhp, lhr = row.lh_pist, row.lh_rod
        if abs(i.v_req) < p.sync.anticipate_velocity:
            if st.live == Q_Q1 and not loaded(s, True, p):
                lhp = O
            elif st.live == Q_Q3 and not loaded(s, False, p):
                lhr = O
        return lhp, lhr
    fr, to = TABLE[st.live], TABLE[st.target]
    out_pist = direction(st.target) < 0  # outflow valve is LH_pist when retracting
    if st.kind == Kind.TO_PUMP:
        if out_pist:
            return V_PRESET, fr.lh_rod
        return fr.lh_pist, V_PRESET
    if st.kind == Kind.TO_MOTOR:
        if ph == P_OPENING:
            return to.lh_pist, to.lh_rod
        if out_pist:
            return V_FIELD, to.lh_rod
        return to.lh_pist, V_FIELD
    # rest / smooth reversal: every valve goes to its new mode at once; the opening
    # interlock in step() holds a closed valve on a loaded chamber until pre-pressurised
    return to.lh_pist, to.lh_rod


def _closing_lh(st: SyncState, i: SyncInputs, p: ControllerParams) -> tuple[Valve, Valve]:
    """A stop's LH modes: the valve of a loaded chamber closes at once. With a run-down
    (``rundown_time`` > 0) and one chamber loaded, the other chamber's valve stays open
    (if the live quadrant had it open or metering) until the make-up has run down: the rod
    is held by the loaded chamber's valve, and the pump's speed falls to 0 without a step
    in what it is connected to."""
    if p.sync.rundown_time <= 0.0:
        return C, C
    s = i.sensors
    lp, lr = loaded(s, True, p), loaded(s, False, p)
    if lp == lr:
        return C, C
    row = TABLE[st.live]
    if lp:
        return C, (C if row.lh_rod == C else O)
    return (C if row.lh_pist == C else O), C


def _diffs(st: SyncState, p: ControllerParams) -> tuple[bool, bool]:
    ph = st.phase
    if ph == P_CLOSING and p.sync.rundown_time > 0.0:
        row = TABLE[st.live]  # the low side stays on the accumulator while the pump runs down
        return row.diff_pist, row.diff_rod
    if ph in (P_IDLE, P_HOLD, P_CLOSING):
        return False, False
    if ph == P_LIVE:
        row = TABLE[st.live]
        return row.diff_pist, row.diff_rod
    if ph == P_PRESET:
        return st.diff_pist, st.diff_rod
    if ph == P_MAKE:
        to = TABLE[st.target]
        return to.diff_pist, to.diff_rod
    if ph in (P_PREPRESS, P_OPENING) and st.kind == Kind.REST:
        return st.diff_pist, st.diff_rod  # the new one opens in MAKE, after the LH valves
    if ph == P_OPENING:
        to = TABLE[st.target]
        return to.diff_pist, to.diff_rod
    return False, False  # BREAK


def _motor(st: SyncState, i: SyncInputs, p: ControllerParams,
           ) -> tuple[Motor, Quadrant, float, bool, float]:
    """(mode, area quadrant, velocity, prepress port A, prepress target)."""
    ph, s = st.phase, i.sensors
    if ph == P_CLOSING and st.t_phase > p.sync.close_time and p.sync.rundown_time > 0.0:
        # the loaded chamber is sealed: the make-up runs down over rundown_time
        left = 1.0 - (st.t_phase - p.sync.close_time) / p.sync.rundown_time
        return M_RUNDOWN, Q_NONE, left if left > 0.0 else 0.0, True, 0.0
    if ph in (P_IDLE, P_HOLD, P_CLOSING):
        return M_ZERO, Q_NONE, 0.0, True, 0.0
    if ph == P_LIVE:
        return M_FOLLOW, st.live, i.v_req, True, 0.0
    if st.kind == Kind.REST:
        to = TABLE[st.target]
        # pre-pressurise the port whose LH valve must open on a loaded chamber (either side:
        # a chamber can hold trapped pressure against the direction of the new motion)
        need = _needs_prepress(st, s, p) if ph == P_PREPRESS else 0
        if need == 1:
            return M_PREPRESS, Q_NONE, 0.0, True, s.p_pist
        if need == 2:
            return M_PREPRESS, Q_NONE, 0.0, False, s.p_rod
        # hold the port of the loaded chamber whose valve opens, once it is isolated
        if to.lh_pist == O and direction(st.target) < 0 and not st.diff_pist:
            return M_PREPRESS, Q_NONE, 0.0, True, s.p_pist
        if to.lh_rod == O and direction(st.target) > 0 and not st.diff_rod:
            return M_PREPRESS, Q_NONE, 0.0, False, s.p_rod
        return M_ZERO, Q_NONE, 0.0, True, 0.0
    if st.kind == Kind.SMOOTH:
        return M_FOLLOW, st.target, i.v_req, True, 0.0
    # force switches: the pump speed changes where the differential flow has a way out.
    # In the ``speed_early`` switches at once; otherwise the speed change starts
    # ``speed_lead_for`` before the new Diff valve opens (see there).
    switch_early = (st.live, st.target) in early_switches(p)
    lead_ok = ph == P_BREAK and st.t_phase >= (
        p.actuator.diff_switch_time + p.sync.diff_margin
        - speed_lead_for(st.live, st.target, i.v_req, p))
    if (ph == P_PRESET and not switch_early) or (
            ph == P_BREAK and not switch_early and not lead_ok):
        return M_FOLLOW, st.live, i.v_req, True, 0.0
    return M_FOLLOW, st.target, i.v_req, True, 0.0


def _aged(s0: SyncState, dt: float) -> SyncState:
    """The state one period on: its timers advanced by ``dt`` [s]."""
    phase, live, target, kind, t_phase, lhp, lhr, diff_pist, diff_rod, t_lhp, t_lhr, t_switch, \
        held = s0
    return new_record(SyncState, (phase, live, target, kind, t_phase + dt, lhp, lhr, diff_pist,
                                  diff_rod, t_lhp + dt, t_lhr + dt, t_switch + dt, held))


def _live_events(st: SyncState, s0: SyncState, t: float) -> tuple[Event, ...]:
    """A quadrant gone live, or the standstill reached, this period."""
    if st.live != s0.live and st.phase == P_LIVE:
        return (Event(t, "quadrant_live", f"{s0.live.name} -> {st.live.name} live"),)
    if st.phase != s0.phase and st.phase == P_IDLE:
        return (Event(t, "quadrant_live", f"{s0.live.name} -> NONE"),)
    return NO_EVENTS


def _interlocked(st: SyncState, i: SyncInputs, p: ControllerParams,
                 ) -> tuple[Valve, Valve, bool, bool]:
    """The phase's valve commands after the interlocks: a closed LH valve opens on a loaded
    chamber only when pre-pressurised; Diff valves never both, break before make."""
    s = i.sensors
    lhp, lhr = _lh_modes(st, i, p)
    if st.lhp == C and lhp != C and not may_open(s, True, p):
        lhp = C
    if st.lhr == C and lhr != C and not may_open(s, False, p):
        lhr = C
    dp, dr = _diffs(st, p)
    if dp and dr:  # never both; keep the one that was already open
        dp, dr = st.diff_pist and not st.diff_rod, st.diff_rod
    if (dp and not st.diff_pist and st.diff_rod) or (dr and not st.diff_rod and st.diff_pist):
        dp, dr = False, False  # break before make
    return lhp, lhr, dp, dr


def step(
    state: SyncState, inp: SyncInputs, params: ControllerParams, dt: float
) -> tuple[SyncState, SyncOutputs, tuple[Event, ...]]:
    """One period of the synchroniser: age the timers, fire the first matching row of
    :data:`TRANSITIONS`, then command the valves and the motor for the phase."""
    st, fault, events = transition(_aged(state, dt), inp, params)
    if st.live != state.live or st.phase != state.phase:
        events = events + _live_events(st, state, inp.t)
    lhp, lhr, dp, dr = _interlocked(st, inp, params)
    t_lhp = 0.0 if (st.lhp == C and lhp != C) else st.t_lhp
    t_lhr = 0.0 if (st.lhr == C and lhr != C) else st.t_lhr
    mode, mq, v_m, port_a, p_t = _motor(st, inp, params)
    meter_q = st.target if _IS_TRANSIENT[st.phase] else st.live
    phase, live, target, kind, t_phase, _, _, _, _, _, _, t_switch, held = st
    st = new_record(SyncState, (phase, live, target, kind, t_phase, lhp, lhr, dp, dr, t_lhp,
                                t_lhr, t_switch, held))
    pt = params.sync.peak_time
    out = new_record(SyncOutputs, (
        live, phase, lhp, lhr, lhp == O and t_lhp < pt, lhr == O and t_lhr < pt,
        dp, dr, mode, mq, v_m, port_a, p_t, meter_q, fault,
    ))
    return st, out, events
