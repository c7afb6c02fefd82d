"""The synchroniser's valve table per quadrant and the chamber checks it opens valves by.

:data:`TABLE` gives each quadrant's valve set (the table in :mod:`eha_ctrl.sequencer`'s
doc); :func:`loaded`, :func:`prepressed` and :func:`may_open` decide whether a load-holding
valve may open on a chamber (unloaded, or its pump port pre-pressurised).
"""

from __future__ import annotations

from typing import NamedTuple

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import (
    Q_NONE,
    Q_Q1,
    Q_Q2,
    Q_Q3,
    Q_Q4,
    V_CLOSED,
    V_METER,
    V_OPEN,
    Quadrant,
    Sensors,
    Valve,
)

C, O, M = V_CLOSED, V_OPEN, V_METER  # short names for the valve table


class ValveSet(NamedTuple):
    """The valves of one quadrant: LH valve modes and Diff valves open."""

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
    """The pump quadrants Q1 and Q3."""
    return q in (Q_Q1, Q_Q3)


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
