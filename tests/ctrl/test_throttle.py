"""Active throttling: field, set-point, PI with anti-windup, engaged only near the boundary."""

from __future__ import annotations

import pytest

from eha_ctrl import throttle as th
from eha_ctrl.throttle import ThrottleInputs, ThrottleState
from eha_ctrl.types import Quadrant as Q
from tests.ctrl.helpers import BAR, P

A = P.actuator
TP = P.throttle
DT = 1e-3


@pytest.mark.parametrize("q", [1e-4, 3e-4, 6e-4])
@pytest.mark.parametrize("dp", [2 * BAR, 10 * BAR, 40 * BAR])
def test_field_inverts_the_orifice_law(q: float, dp: float) -> None:
    i = th.field_current(A, q, dp)
    s = (i - A.lh_current_crack) / (A.lh_current_full - A.lh_current_crack)
    if s < 1.0:
        assert A.lh_k * s * dp**0.5 == pytest.approx(q)
    else:
        assert A.lh_k * dp**0.5 <= q


def test_field_closed_without_flow() -> None:
    assert th.field_current(A, 0.0, 10 * BAR) == A.lh_current_crack


def test_setpoint_keeps_the_inflow_chamber_above_the_accumulator() -> None:
    p_acc, p_b = 3 * BAR, 3 * BAR
    for pl in (-10 * BAR, -6 * BAR, 0.0):
        dp = th.dp_setpoint(P, Q.Q1, pl, p_acc, p_b)
        p_rod = p_b + dp
        p_pist = pl + A.alpha * p_rod
        assert p_pist == pytest.approx(p_acc + TP.inflow_margin)
    for pl in (10 * BAR, 6 * BAR):
        dp = th.dp_setpoint(P, Q.Q3, pl, p_acc, 3 * BAR)
        p_pist = 3 * BAR + dp
        p_rod = (p_pist - pl) / A.alpha
        assert p_rod == pytest.approx(p_acc + TP.inflow_margin)


def _inp(q: Q, p_load: float, p_inflow: float, flow: float = 3e-4) -> ThrottleInputs:
    return ThrottleInputs(q, flow, p_load, 3 * BAR, p_inflow, 3 * BAR)


def test_fully_open_away_from_the_boundary() -> None:
    # Q1 with 50 bar resistive load: the piston chamber is far above the accumulator
    s, out, _ = th.step(ThrottleState(), _inp(Q.Q1, 50 * BAR, 52 * BAR), P, DT)
    assert out.current == A.lh_current_full
    assert not out.engaged


def test_engaged_near_the_boundary() -> None:
    s, out, _ = th.step(ThrottleState(), _inp(Q.Q1, -8 * BAR, 6 * BAR), P, DT)
    assert out.engaged
    assert out.current < A.lh_current_full


def test_closes_further_when_the_inflow_chamber_falls() -> None:
    s = ThrottleState()
    s, ok, _ = th.step(s, _inp(Q.Q1, -8 * BAR, 6 * BAR), P, DT)
    s2, low, _ = th.step(s, _inp(Q.Q1, -8 * BAR, 3 * BAR), P, DT)
    assert low.current < ok.current


def test_integrator_winds_up_no_further_at_the_low_clamp() -> None:
    s = ThrottleState()
    for _ in range(2000):  # inflow chamber far too low for ever: dp_cmd clamps at dp_max
        s, out, _ = th.step(s, _inp(Q.Q1, -30 * BAR, 0.5 * BAR), P, DT)
    frozen = s.integ
    s, out, _ = th.step(s, _inp(Q.Q1, -30 * BAR, 0.5 * BAR), P, DT)
    assert out.dp_set == TP.dp_max
    assert s.integ == frozen
    # and recovers at once when the chamber is fine again
    s, out, _ = th.step(s, _inp(Q.Q1, 50 * BAR, 60 * BAR), P, DT)
    s, out, _ = th.step(s, _inp(Q.Q1, 50 * BAR, 60 * BAR), P, DT)
    assert s.integ <= frozen


def test_integrator_does_not_wind_past_full_opening() -> None:
    s = ThrottleState()
    for _ in range(2000):  # chamber high for ever: the valve is fully open
        s, out, _ = th.step(s, _inp(Q.Q1, 50 * BAR, 60 * BAR), P, DT)
    assert out.current == A.lh_current_full
    # a sudden need is met within a few periods (no wound-up integrator to unwind)
    s, out, _ = th.step(s, _inp(Q.Q1, -8 * BAR, 2 * BAR), P, DT)
    assert out.engaged
