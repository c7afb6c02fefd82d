"""Quadrant state machine with active hysteresis on the filtered load pressure.

Direction comes from the velocity request with a dead band; inside the dead band the
last direction is kept (a reversal passes through it) until the request has stayed
there for ``standstill_time``, then the request is NONE. The mode within a direction
comes from the hysteresis band on p_load = p_pist - alpha*p_rod (docs/physics.md):

========  =================  ==============================================
from      to                 guard (first match wins)
========  =================  ==============================================
any       NONE               in the dead band for standstill_time
NONE/Q3/Q4 Q1 or Q2          v_req > +deadband: Q2 if p_load < ext_enter_q2 else Q1
NONE/Q1/Q2 Q3 or Q4          v_req < -deadband: Q4 if p_load > ret_enter_q4 else Q3
Q1        Q2                 p_load < ext_enter_q2
Q2        Q1                 p_load > ext_return_q1
Q3        Q4                 p_load > ret_enter_q4
Q4        Q3                 p_load < ret_return_q3
========  =================  ==============================================

Below ``switch_min_velocity`` (stopping, starting) a load-driven switch waits until p_load
is ``switch_force_margin`` beyond its edge: the pump-mode quadrant's throttle holds the load
that far, and a valve change at almost zero speed gains nothing.

A quadrant change excites the load: the pressures ring at about 10 Hz for a few tenths of
a second, and p_load swings by up to +-9 bar, more than twice the band. So while a force
switch is under way (requested, not yet live) and for ``switch_settle_time`` after any
quadrant went live, a load-driven switch needs p_load ``switch_settle_margin`` beyond its
edge (a real load step passes that at once); without the guard a load that sits inside the
band is thrown across both edges in turn and the quadrants chatter. A quadrant's own
transient then re-triggers the way back only if it exceeds the band plus that margin
(docs/control.md, "No chattering").

The block only *requests* a quadrant; the synchroniser decides when it is live.
Every change of the request is reported as an event with its cause.

>>> from eha_ctrl.params import load_params
>>> P = load_params()
>>> s = QuadrantState()
>>> s, q, ev = step(s, QuadrantInputs(0.1, 2.0e5, 1.0e5, 0.0), P, 1e-3)
>>> q.name, ev[0].detail
('Q1', 'NONE -> Q1: v_req +0.100 m/s, p_load +1.3 bar')
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from eha_ctrl.params import ControllerParams, QuadrantParams
from eha_ctrl.types import (
    NO_EVENTS,
    Q_NONE,
    Q_Q1,
    Q_Q2,
    Q_Q3,
    Q_Q4,
    Event,
    Quadrant,
    new_record,
)
from eha_ctrl.valve_table import direction

Q = Quadrant


class QuadrantState(NamedTuple):
    requested: Quadrant = Q_NONE
    direction: int = 0  # +1 extending, -1 retracting, 0 none
    p_load: float = 0.0  # filtered load pressure [Pa]
    t_dead: float = 0.0  # time in the dead band [s]
    primed: bool = False  # filter initialised
    live: Quadrant = Q_NONE  # the live quadrant of the last period
    settle: float = 0.0  # time left of the guard after a quadrant went live [s]


class QuadrantInputs(NamedTuple):
    v_req: float  # [m/s]
    p_pist: float  # [Pa]
    p_rod: float  # [Pa]
    t: float  # [s] for event stamps
    live: Quadrant = Q_NONE  # the quadrant the synchroniser has live


# Guard(direction, p_load_filtered, params) -> bool, ordered per current request.
Guard = Callable[[int, float, QuadrantParams], bool]


def _ext(d: int, p: float, qp: QuadrantParams) -> Quadrant:
    return Q_Q2 if p < qp.ext_enter_q2 else Q_Q1


def _ret(d: int, p: float, qp: QuadrantParams) -> Quadrant:
    return Q_Q4 if p > qp.ret_enter_q4 else Q_Q3


# (from-set, guard, to-function, cause text); first match wins.
TRANSITIONS: tuple[tuple[frozenset[Quadrant], Guard, Callable[..., Quadrant], str], ...] = (
    (frozenset({Q_NONE, Q_Q3, Q_Q4}), lambda d, p, qp: d > 0, _ext, "v_req"),
    (frozenset({Q_NONE, Q_Q1, Q_Q2}), lambda d, p, qp: d < 0, _ret, "v_req"),
    (frozenset({Q_Q1}), lambda d, p, qp: p < qp.ext_enter_q2, lambda *a: Q_Q2, "p_load < enter"),
    (frozenset({Q_Q2}), lambda d, p, qp: p > qp.ext_return_q1, lambda *a: Q_Q1, "p_load > return"),
    (frozenset({Q_Q3}), lambda d, p, qp: p > qp.ret_enter_q4, lambda *a: Q_Q4, "p_load > enter"),
    (frozenset({Q_Q4}), lambda d, p, qp: p < qp.ret_return_q3, lambda *a: Q_Q3, "p_load < return"),
)


def _far_beyond(cur: Quadrant, p: float, qp: QuadrantParams, m: float) -> bool:
    """p_load beyond the edge that leaves ``cur`` by at least ``m`` [Pa]."""
    if cur == Q_Q1:
        return p < qp.ext_enter_q2 - m
    if cur == Q_Q2:
        return p > qp.ext_return_q1 + m
    if cur == Q_Q3:
        return p > qp.ret_enter_q4 + m
    return p < qp.ret_return_q3 - m


def _load_driven(a: Quadrant, b: Quadrant) -> bool:
    """a -> b is a force switch (same direction, other mode)."""
    return a != b and a != Q_NONE and direction(a) == direction(b)


def p_load_of(p_pist: float, p_rod: float, alpha: float) -> float:
    """Load pressure p_pist - alpha*p_rod [Pa] (force on the piston area)."""
    return p_pist - alpha * p_rod


def step(
    state: QuadrantState, inp: QuadrantInputs, params: ControllerParams, dt: float
) -> tuple[QuadrantState, Quadrant, tuple[Event, ...]]:
    """One period: (new state, requested quadrant, events)."""
    qp = params.quadrant
    v, p_pist, p_rod, t, live = inp  # unpacked once: a local reads in a fraction of a
    cur, d0, pl, t_dead, primed, live0, settle = state  # named field's time
    raw = p_pist - params.actuator.alpha * p_rod
    if not math.isfinite(raw):
        raw = pl  # an absent/implausible pressure must not poison the filter
    if primed and qp.filter_time > 0.0:
        a = dt / (qp.filter_time + dt)
        pl = pl + a * (raw - pl)
    else:
        pl = raw
    db = qp.direction_deadband
    if v > db:
        d, t_dead = 1, 0.0
    elif v < -db:
        d, t_dead = -1, 0.0
    else:
        t_dead += dt
        d = d0 if t_dead < qp.standstill_time else 0
    new = cur
    cause = ""
    settle = settle - dt if settle > 0.0 else 0.0
    if live != live0 and live != Q_NONE:
        settle = qp.switch_settle_time  # a quadrant just went live: its transient
    # a force switch under way or a quadrant settling: p_load is no load measurement, a
    # load-driven switch needs it switch_settle_margin beyond its edge; stopping or
    # starting: switch_force_margin
    margin = 0.0
    if settle > 0.0 or _load_driven(live, cur):
        margin = qp.switch_settle_margin
    if abs(v) < qp.switch_min_velocity and qp.switch_force_margin > margin:
        margin = qp.switch_force_margin
    if d == 0:
        new, cause = Q_NONE, "standstill"
    else:
        # cheap pre-check: can any row of the table fire from cur? (the table decides)
        if cur == Q_Q1:
            fire = d < 0 or pl < qp.ext_enter_q2
        elif cur == Q_Q2:
            fire = d < 0 or pl > qp.ext_return_q1
        elif cur == Q_Q3:
            fire = d > 0 or pl > qp.ret_enter_q4
        elif cur == Q_Q4:
            fire = d > 0 or pl < qp.ret_return_q3
        else:
            fire = True
        for src, guard, to, why in (TRANSITIONS if fire else ()):
            if cur in src and guard(d, pl, qp):
                # a direction guard only fires on a real direction change
                if why == "v_req":
                    if (d > 0 and cur in (Q_Q1, Q_Q2)) or (d < 0 and cur in (Q_Q3, Q_Q4)):
                        continue
                elif margin > 0.0 and not _far_beyond(cur, pl, qp, margin):
                    continue  # not worth it (stopping) or a transient (settling)
                new, cause = to(d, pl, qp), why
                break
    events = NO_EVENTS
    if new != cur:
        detail = f"{cur.name} -> {new.name}: "
        if cause == "v_req":
            detail += f"v_req {v:+.3f} m/s, p_load {pl / 1e5:+.1f} bar"
        elif cause == "standstill":
            detail += f"|v_req| <= {db} m/s for {qp.standstill_time} s"
        else:
            edge = {
                (Q_Q1, Q_Q2): qp.ext_enter_q2, (Q_Q2, Q_Q1): qp.ext_return_q1,
                (Q_Q3, Q_Q4): qp.ret_enter_q4, (Q_Q4, Q_Q3): qp.ret_return_q3,
            }[(cur, new)]
            op = "<" if cause.startswith("p_load <") else ">"
            detail += f"p_load {pl / 1e5:+.2f} bar {op} {edge / 1e5:+.2f} bar"
        events = (Event(t, "quadrant_request", detail),)
    return new_record(QuadrantState, (new, d, pl, t_dead, True, live, settle)), new, events
