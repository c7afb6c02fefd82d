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
(SYNC_TIMEOUT). Phase changes are the rows of ``NEXT``: (phase, guard, next), first
match wins.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import (
    M_FOLLOW,
    M_PREPRESS,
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
    Q_Q2,
    Q_Q3,
    Q_Q4,
    V_CLOSED,
    V_FIELD,
    V_METER,
    V_OPEN,
    V_PRESET,
    Event,
    Fault,
    Motor,
    Phase,
    Quadrant,
    Sensors,
    Valve,
)

Q = Quadrant
C, O, M = V_CLOSED, V_OPEN, V_METER  # short names for the valve tables


class ValveSet(NamedTuple):
    lh_pist: Valve
    lh_rod: Valve
    diff_pist: bool
    diff_rod: bool


TABLE: dict[Quadrant, ValveSet] = {
    Q_NONE: ValveSet(C, C, False, False),
    Q_Q1: ValveSet(C, M, False, True),
    Q_Q2: ValveSet(O, O, True, False),
    Q_Q3: ValveSet(M, C, True, False),
    Q_Q4: ValveSet(O, O, False, True),
}


def direction(q: Quadrant) -> int:
    """+1 extending (Q1, Q2), -1 retracting (Q3, Q4), 0 NONE."""
    return 0 if q == Q_NONE else (1 if q in (Q_Q1, Q_Q2) else -1)


def is_pump(q: Quadrant) -> bool:
    return q in (Q_Q1, Q_Q3)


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
    v_motor: float  # [m/s]
    prepress_port_a: bool
    p_target: float  # [Pa] PREPRESS target
    meter_quadrant: Quadrant  # which pump quadrant's throttle set-point METER/PRESET use
    fault: int  # Fault bits raised here (SYNC_TIMEOUT)


# ---------------------------------------------------------------- chamber bookkeeping
def loaded(s: Sensors, pist: bool, params: ControllerParams) -> bool:
    """The chamber holds load: its pressure exceeds the accumulator by loaded_dp."""
    p = s.p_pist if pist else s.p_rod
    return p - s.p_acc > params.sync.loaded_dp


def prepressed(s: Sensors, pist: bool, params: ControllerParams) -> bool:
    """The chamber's pump port is within tolerance of (or above) the chamber pressure."""
    if pist:
        return s.p_a >= s.p_pist - params.sync.prepress_tolerance
    return s.p_b >= s.p_rod - params.sync.prepress_tolerance


def may_open(s: Sensors, pist: bool, params: ControllerParams) -> bool:
    """Opening an LH valve is allowed: chamber unloaded or its port pre-pressurised."""
    return (not loaded(s, pist, params)) or prepressed(s, pist, params)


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


# (phase, guard, next phase or a function of the state); first match wins.
NEXT: tuple[tuple[Phase, Guard, Callable[..., Phase]], ...] = (
    (P_PRESET, lambda st, i, p: st.t_phase >= p.sync.preset_time,
     lambda st, i, p: P_BREAK if _diff_changes(st) else P_LIVE),
    (P_BREAK, _diff_closed,
     lambda st, i, p: _rest_after_break(st, i, p) if st.kind == Kind.REST else P_MAKE),
    (P_PREPRESS, lambda st, i, p: _needs_prepress(st, i.sensors, p) == 0,
     lambda st, i, p: P_OPENING),
    (P_OPENING, _opened, lambda st, i, p: _after_opening(st)),
    (P_MAKE, _diff_made,
     lambda st, i, p: P_OPENING if st.kind == Kind.TO_MOTOR else P_LIVE),
    (P_CLOSING, lambda st, i, p: st.t_phase >= p.sync.close_time,
     lambda st, i, p: P_IDLE),
)

TRANSIENT = frozenset({P_PRESET, P_BREAK, P_PREPRESS, P_OPENING, P_MAKE})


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


# ---------------------------------------------------------------- valve commands
def _lh_modes(st: SyncState, i: SyncInputs, p: ControllerParams) -> tuple[Valve, Valve]:
    """Commanded LH modes for the state's phase (before the opening interlock)."""
    ph = st.phase
    s = i.sensors
    if ph in (P_IDLE, P_HOLD, P_CLOSING):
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


def _diffs(st: SyncState) -> tuple[bool, bool]:
    ph = st.phase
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
    switch_early = (st.live, st.target) in _early(p)
    lead_ok = ph == P_BREAK and st.t_phase >= (
        p.actuator.diff_switch_time + p.sync.diff_margin
        - speed_lead_for(st.live, st.target, i.v_req, p))
    if (ph == P_PRESET and not switch_early) or (
            ph == P_BREAK and not switch_early and not lead_ok):
        return M_FOLLOW, st.live, i.v_req, True, 0.0
    return M_FOLLOW, st.target, i.v_req, True, 0.0


def speed_lead_for(a: Quadrant, b: Quadrant, v: float, p: ControllerParams) -> float:
    """How long [s] before the new Diff valve is commanded open the pump speed of a force
    switch a -> b starts to change (at most the whole BREAK: the speed changes at once).

    The Diff valves swap the chamber the pump serves: at the same velocity the speed must
    change by the area ratio 1/alpha, which the drive (rotor inertia, 6 kW) needs tens of
    ms for (J*|w1^2 - w0^2|/(2*P), ~28 ms at 0.15 m/s). Until the swap the velocity the
    pump stands for is D*w/A_old, after it D*w/A_new: the swap should fall inside the speed
    ramp so that neither error is the whole step. The ramp grows with the velocity; the
    lead is a table over |v| (``lead_velocities``, linear in between, constant beyond)
    per switch (``speed_lead_q1_q2`` ...), measured on the reference rig with its
    force-controlled load.
    """
    sy = p.sync
    if a == Q_Q1:
        tab = sy.speed_lead_q1_q2
    elif a == Q_Q2:
        tab = sy.speed_lead_q2_q1
    elif a == Q_Q3:
        tab = sy.speed_lead_q3_q4
    else:
        tab = sy.speed_lead_q4_q3
    vs = sy.lead_velocities
    av = v if v >= 0.0 else -v
    if av <= vs[0]:
        lead = tab[0]
    elif av >= vs[2]:
        lead = tab[2]
    else:
        k = 0 if av < vs[1] else 1
        lead = tab[k] + (av - vs[k]) / (vs[k + 1] - vs[k]) * (tab[k + 1] - tab[k])
    hi = p.actuator.diff_switch_time + sy.diff_margin
    return hi if lead > hi else lead


_EARLY_CACHE: dict[tuple[str, ...], frozenset[tuple[Quadrant, Quadrant]]] = {}


def _early(p: ControllerParams) -> frozenset[tuple[Quadrant, Quadrant]]:
    key = p.sync.speed_early
    got = _EARLY_CACHE.get(key)
    if got is None:
        got = frozenset((Q(int(t[1])), Q(int(t[4]))) for t in key)
        _EARLY_CACHE[key] = got
    return got


def step(
    state: SyncState, inp: SyncInputs, params: ControllerParams, dt: float
) -> tuple[SyncState, SyncOutputs, tuple[Event, ...]]:
    """One period of the synchroniser."""
    s0 = state
    events: tuple[Event, ...] = NO_EVENTS
    fault = 0
    ph0, live0 = s0.phase, s0.live
    # steady in a live quadrant (the common period): no phase logic, no timer-advanced copy
    steady = ph0 == P_LIVE and not inp.hold and inp.requested == live0
    tick = dt if steady else 0.0  # timers still to advance when the state is rebuilt
    if steady:
        st = s0
    else:
        st = SyncState(s0.phase, s0.live, s0.target, s0.kind, s0.t_phase + dt, s0.lhp, s0.lhr,
                       s0.diff_pist, s0.diff_rod, s0.t_lhp + dt, s0.t_lhr + dt,
                       s0.t_switch + dt, s0.held)
    if steady:
        pass
    elif inp.hold:
        if st.phase != P_HOLD or not st.held:
            st = _replace(st, phase=P_HOLD, live=Q_NONE, target=Q_NONE, t_phase=0.0,
                          held=True)
    elif st.phase == P_HOLD:
        if st.held:  # the supervisor held and has released (reset): start again at rest
            st = _replace(st, phase=P_IDLE, t_phase=0.0, held=False)
    elif st.phase == P_IDLE:
        if inp.requested != Q_NONE:
            st = _begin(st, inp.requested, inp, params)
    elif st.phase == P_LIVE:
        if inp.requested != st.live:
            st = _begin(st, inp.requested, inp, params)
    else:
        for ph, guard, nxt in NEXT:
            if st.phase == ph and guard(st, inp, params):
                new = nxt(st, inp, params)
                if new == P_LIVE:
                    st = _replace(st, phase=P_LIVE, live=st.target, t_phase=0.0)
                elif new == P_IDLE:
                    st = _replace(st, phase=P_IDLE, live=Q_NONE, t_phase=0.0)
                else:
                    st = _replace(st, phase=new, t_phase=0.0)
                break
        else:
            if st.phase in TRANSIENT and st.t_phase > params.sync.prepress_timeout:
                fault = int(Fault.SYNC_TIMEOUT)
                events = (Event(inp.t, "sync_timeout",
                                f"{st.phase.name} of {st.live.name} -> {st.target.name} "
                                f"not done after {params.sync.prepress_timeout} s"),)
                st = _replace(st, phase=P_HOLD, live=Q_NONE, target=Q_NONE, t_phase=0.0,
                              held=False)
    if st.live != live0 and st.phase == P_LIVE:
        events = events + (Event(inp.t, "quadrant_live",
                                 f"{live0.name} -> {st.live.name} live"),)
    elif st.phase != ph0 and st.phase == P_IDLE:
        events = events + (Event(inp.t, "quadrant_live", f"{live0.name} -> NONE"),)
    s = inp.sensors
    if steady:  # the live quadrant's row (what _lh_modes, _diffs and _motor give in LIVE)
        row = TABLE[live0]
        lhp, lhr = row.lh_pist, row.lh_rod
        v_req = inp.v_req
        if (v_req if v_req >= 0.0 else -v_req) < params.sync.anticipate_velocity:
            lhp, lhr = _lh_modes(st, inp, params)
    else:
        lhp, lhr = _lh_modes(st, inp, params)
    # interlock: a closed valve opens on a loaded chamber only when pre-pressurised
    if st.lhp == C and lhp != C and not may_open(s, True, params):
        lhp = C
    if st.lhr == C and lhr != C and not may_open(s, False, params):
        lhr = C
    t_lhp = 0.0 if (st.lhp == C and lhp != C) else st.t_lhp + tick
    t_lhr = 0.0 if (st.lhr == C and lhr != C) else st.t_lhr + tick
    if steady:
        dp, dr = row.diff_pist, row.diff_rod
    else:
        dp, dr = _diffs(st)
    if dp and dr:  # never both; keep the one that was already open
        dp, dr = st.diff_pist and not st.diff_rod, st.diff_rod
    if (dp and not st.diff_pist and st.diff_rod) or (dr and not st.diff_rod and st.diff_pist):
        dp, dr = False, False  # break before make
    if steady:
        mode, mq, v_m, port_a, p_t = M_FOLLOW, live0, inp.v_req, True, 0.0
        meter_q = live0
    else:
        mode, mq, v_m, port_a, p_t = _motor(st, inp, params)
        meter_q = st.target if st.phase in TRANSIENT else st.live
    st = SyncState(st.phase, st.live, st.target, st.kind, st.t_phase + tick, lhp, lhr, dp, dr,
                   t_lhp, t_lhr, st.t_switch + tick, st.held)
    pt = params.sync.peak_time
    out = SyncOutputs(
        st.live, st.phase, lhp, lhr, lhp == O and t_lhp < pt, lhr == O and t_lhr < pt,
        dp, dr, mode, mq, v_m, port_a, p_t, meter_q, fault,
    )
    return st, out, events
