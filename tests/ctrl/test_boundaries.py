"""Operating boundaries follow from the physics and order as in paper 002, Fig. 2.2."""

from __future__ import annotations

import pytest

from eha_ctrl import boundaries as b
from tests.ctrl.helpers import BAR, P

A = P.actuator


def test_friction_boundary_sign_follows_velocity() -> None:
    assert b.p_bound_fric(A, 0.1) > 0 > b.p_bound_fric(A, -0.1)
    assert b.p_bound_fric(A, 0.1) == pytest.approx((300 + 200) / A.area_piston)


def test_valve_drop_is_quadratic_in_flow() -> None:
    assert b.valve_dp(A, A.lh_rated_flow) == pytest.approx(A.lh_rated_dp)
    assert b.valve_dp(A, 0.5 * A.lh_rated_flow) == pytest.approx(0.25 * A.lh_rated_dp)


@pytest.mark.parametrize("v", [0.05, 0.15])
def test_throttling_extends_the_pump_quadrant(v: float) -> None:
    p_acc = 3 * BAR
    open_ = b.p_bound_valve(A, v, p_acc)
    thr = b.p_bound_throttle(A, v, p_acc, 20 * BAR)
    assert thr < open_ < b.p_bound_acc(A, v, p_acc) + 1.0
    # the arm band's lower edge lies inside the throttled Q1 region
    assert thr < P.quadrant.ext_enter_q2


def test_throttle_boundary_range_over_accumulator_limits() -> None:
    lo, hi = b.p_bound_throttle_range(A, 0.1, 1.2 * BAR, 10 * BAR, 20 * BAR)
    assert lo < hi
    lo3, hi3 = b.p_bound_throttle_range(A, -0.1, 1.2 * BAR, 10 * BAR, 20 * BAR)
    assert lo3 < hi3 and lo3 > 0


def test_power_limit_velocity() -> None:
    # 144 bar at the pump: 6 kW allows a bit less than 0.13 m/s on the piston area
    v = b.v_max_power(A, A.area_piston, 144 * BAR, 1.0)
    assert 0.11 < v < 0.13
    assert b.v_max_power(A, A.area_piston, 0.0, 1.0) == pytest.approx(
        A.max_speed_rad * A.disp_rad / A.area_piston)


def test_power_limit_counts_the_pump_losses() -> None:
    """Shaft power covers the friction torques (viscous included); in pump mode leakage and
    compression are lost before the chamber, in motor mode the leakage adds to the flow."""
    dp = 220 * BAR
    w = b.speed_max_power(A, dp, 1.0)
    assert w * b.pump_torque(A, dp, w) == pytest.approx(A.power_limit)
    leak = A.pump_leakage * dp
    pump = b.v_max_power(A, A.area_annulus, -dp, 1.0, -1)  # Q3: retracting, B high
    assert pump == pytest.approx((A.disp_rad * w - leak) * (1 - dp / A.bulk_modulus)
                                 / A.area_annulus)
    motor = b.v_max_power(A, A.area_annulus, -dp, 1.0, +1)  # Q2: extending, B high
    assert motor == pytest.approx((A.disp_rad * w + leak) / A.area_annulus)
    assert pump < w * A.disp_rad / A.area_annulus < motor
    assert b.speed_max_power(A, dp, 0.5) < w
