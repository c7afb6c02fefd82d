"""Outer position PI with clamping and anti-windup."""

from __future__ import annotations

import math

import pytest

from eha_ctrl import position as pos
from eha_ctrl.position import PositionInputs, PositionState
from tests.ctrl.helpers import P

PP = P.position


def test_velocity_mode_passes_the_feed_forward() -> None:
    s, v, _ = pos.step(PositionState(0.3), PositionInputs(0.05, math.nan, 0.1), P, 1e-3)
    assert v == 0.05 and s.integ == 0.0


def test_proportional_and_integral_action() -> None:
    s, v, _ = pos.step(PositionState(), PositionInputs(0.0, 0.11, 0.10), P, 1e-3)
    assert v == pytest.approx(PP.kp * 0.01 + PP.ki * 0.01 * 1e-3)


def test_anti_windup_at_the_clamp() -> None:
    s = PositionState()
    for _ in range(1000):
        s, v, _ = pos.step(s, PositionInputs(0.0, 0.30, 0.0), P, 1e-3)
    assert v == PP.v_max_extend
    assert s.integ == 0.0  # clamped all the time: the integrator never ran
    s, v, _ = pos.step(s, PositionInputs(0.0, 0.0, 0.0), P, 1e-3)
    assert v == 0.0
