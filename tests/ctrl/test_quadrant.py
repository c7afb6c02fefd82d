"""Quadrant state machine: hysteresis edges both ways, direction dead band, events."""

from __future__ import annotations

import pytest

from eha_ctrl import quadrant as qm
from eha_ctrl.quadrant import QuadrantInputs, QuadrantState
from eha_ctrl.types import Quadrant as Q
from tests.ctrl.helpers import BAR, P

ALPHA = P.actuator.alpha
DT = 1e-3


def _settle(state: QuadrantState, v: float, p_load: float, n: int = 200):
    """Step n periods at constant v and p_load (p_rod = 3 bar); return the last result."""
    p_rod = 3 * BAR
    p_pist = p_load + ALPHA * p_rod
    events = []
    for k in range(n):
        state, q, ev = qm.step(state, QuadrantInputs(v, p_pist, p_rod, k * DT), P, DT)
        events.extend(ev)
    return state, q, events


@pytest.mark.parametrize(
    ("start", "v", "p_load_bar", "expected"),
    [
        # extending: Q1 holds down to -10 bar, Q2 holds up to -6 bar
        (Q.Q1, 0.1, -9.9, Q.Q1),
        (Q.Q1, 0.1, -10.1, Q.Q2),
        (Q.Q2, 0.1, -6.1, Q.Q2),
        (Q.Q2, 0.1, -5.9, Q.Q1),
        (Q.Q2, 0.1, -8.0, Q.Q2),  # inside the band: stays
        (Q.Q1, 0.1, -8.0, Q.Q1),
        # retracting: Q3 holds up to +10 bar, Q4 holds down to +6 bar
        (Q.Q3, -0.1, 9.9, Q.Q3),
        (Q.Q3, -0.1, 10.1, Q.Q4),
        (Q.Q4, -0.1, 6.1, Q.Q4),
        (Q.Q4, -0.1, 5.9, Q.Q3),
        (Q.Q4, -0.1, 8.0, Q.Q4),
        (Q.Q3, -0.1, 8.0, Q.Q3),
    ],
)
def test_hysteresis_edges(start: Q, v: float, p_load_bar: float, expected: Q) -> None:
    d = 1 if v > 0 else -1
    s0 = QuadrantState(start, d, p_load_bar * BAR, 0.0, True)
    _, q, _ = _settle(s0, v, p_load_bar * BAR)
    assert q == expected


def test_full_hysteresis_loop_switches_once_each_way() -> None:
    s = QuadrantState(Q.Q1, 1, 0.0, 0.0, True)
    seq = []
    for pl in [0, -5, -9, -10.5, -12, -9, -7, -6.5, -5.5, -3, -9.5]:
        s, q, _ = _settle(s, 0.1, pl * BAR, 60)
        seq.append(q)
    assert seq == [Q.Q1, Q.Q1, Q.Q1, Q.Q2, Q.Q2, Q.Q2, Q.Q2, Q.Q2, Q.Q1, Q.Q1, Q.Q1]


@pytest.mark.parametrize(
    ("v", "p_load_bar", "expected"),
    [(0.05, 0.0, Q.Q1), (0.05, -12.0, Q.Q2), (-0.05, 0.0, Q.Q3), (-0.05, 12.0, Q.Q4)],
)
def test_start_from_standstill(v: float, p_load_bar: float, expected: Q) -> None:
    _, q, ev = _settle(QuadrantState(), v, p_load_bar * BAR, 50)
    assert q == expected
    assert ev and ev[0].kind == "quadrant_request" and "NONE ->" in ev[0].detail


def test_reversal_passes_the_dead_band_without_standstill() -> None:
    s, q, _ = _settle(QuadrantState(), 0.05, 50 * BAR, 20)
    assert q == Q.Q1
    s, q, _ = _settle(s, 0.001, 50 * BAR, 50)  # within the dead band, shorter than standstill
    assert q == Q.Q1
    s, q, ev = _settle(s, -0.05, 50 * BAR, 20)
    assert q == Q.Q4
    assert "v_req" in ev[0].detail


def test_standstill_after_dead_band_time() -> None:
    s, q, _ = _settle(QuadrantState(), 0.05, 0.0, 20)
    n = int(P.quadrant.standstill_time / DT) + 5
    s, q, ev = _settle(s, 0.0, 0.0, n)
    assert q == Q.NONE
    assert ev[-1].detail.endswith(f"for {P.quadrant.standstill_time} s")


def test_every_switch_reports_its_cause() -> None:
    s = QuadrantState(Q.Q1, 1, 0.0, 0.0, True)
    s, q, ev = _settle(s, 0.1, -11 * BAR, 100)
    assert q == Q.Q2
    assert len(ev) == 1
    assert "p_load" in ev[0].detail and "< -10.00 bar" in ev[0].detail


def test_filter_rejects_a_one_period_spike() -> None:
    s = QuadrantState(Q.Q1, 1, -8 * BAR, 0.0, True)
    p_rod = 3 * BAR
    s, q, _ = qm.step(s, QuadrantInputs(0.1, -20 * BAR + ALPHA * p_rod, p_rod, 0.0), P, DT)
    assert q == Q.Q1


def test_no_load_driven_switch_while_stopping_unless_far_beyond() -> None:
    s = QuadrantState(Q.Q1, 1, -8 * BAR, 0.0, True)
    slow = P.quadrant.switch_min_velocity * 0.5
    s, q, _ = _settle(s, slow, -10.5 * BAR, 100)
    assert q == Q.Q1  # just beyond -10 bar at creeping speed: held in Q1
    s, q, _ = _settle(s, slow, (-10.0 - 0.1) * BAR - P.quadrant.switch_force_margin, 100)
    assert q == Q.Q2  # far beyond: switches anyway
