"""Motor speed synchronisation: volumetric efficiency, limits, pre-pressurisation."""

from __future__ import annotations

import pytest

from eha_ctrl import speed_sync as ss
from eha_ctrl.boundaries import pump_torque
from eha_ctrl.speed_sync import SpeedInputs, SpeedState
from eha_ctrl.types import Motor
from tests.ctrl.helpers import BAR, P

A = P.actuator
D = A.disp_rad
DT = 1e-3


def _w(q: int, v: float, pa: float, pb: float, mode: Motor = Motor.FOLLOW, **kw) -> ss.SpeedOutputs:
    """One period, already following v (no catch-up ramp)."""
    st = SpeedState(v_cmd=v)
    return ss.step(st, SpeedInputs(mode, q, v, pa, pb, 0.0, 0.0, **kw), P, DT)[1]


def test_catch_up_is_rate_limited() -> None:
    st = SpeedState()
    outs = []
    for _ in range(200):
        st, out, _ = ss.step(st, SpeedInputs(Motor.FOLLOW, 1, 0.1, 3 * BAR, 3 * BAR, 0.0, 0.0),
                             P, DT)
        outs.append(st.v_cmd)
    assert outs[0] == pytest.approx(P.speed.accel_limit * DT)
    assert outs[9] == pytest.approx(10 * P.speed.accel_limit * DT)
    assert outs[-1] == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("q", "v", "pa", "pb", "pump_mode"),
    [
        (1, 0.1, 100 * BAR, 3 * BAR, True),    # Q1: pump, A high
        (2, 0.1, 3 * BAR, 100 * BAR, False),   # Q2: motor, B high
        (3, -0.1, 3 * BAR, 100 * BAR, True),   # Q3: pump, B high
        (4, -0.1, 100 * BAR, 3 * BAR, False),  # Q4: motor, A high
    ],
)
def test_volumetric_efficiency_divides_in_pump_and_multiplies_in_motor_mode(
        q: int, v: float, pa: float, pb: float, pump_mode: bool) -> None:
    area = A.area_piston if q in (1, 4) else A.area_annulus
    ideal = area * v / D
    out = _w(q, v, pa, pb)
    w_geo = abs(ideal)
    eta = 1.0 - A.pump_leakage * abs(pa - pb) / (D * abs(out.speed))
    assert out.speed * ideal > 0
    if pump_mode:  # and the delivered oil is compressed by dp
        comp = 1.0 - abs(pa - pb) / A.bulk_modulus
        assert abs(out.speed) == pytest.approx(w_geo / comp / (
            1.0 - A.pump_leakage * abs(pa - pb) / (D * abs(out.speed))))
        assert abs(out.speed) > w_geo
    else:
        assert abs(out.speed) == pytest.approx(w_geo * (1.0 - A.pump_leakage * abs(pa - pb) /
                                                         (D * w_geo)))
        assert abs(out.speed) < w_geo
    assert 0.9 < eta < 1.0


def test_speed_limit() -> None:
    out = _w(1, 1.0, 3 * BAR, 3 * BAR)
    assert out.speed == pytest.approx(A.max_speed_rad)
    assert out.limits & ss.LIMIT_SPEED


def test_power_limit() -> None:
    dp = 200 * BAR
    out = _w(1, 0.2, dp + 3 * BAR, 3 * BAR)
    assert out.limits & ss.LIMIT_POWER
    assert out.speed * pump_torque(A, dp, out.speed) == pytest.approx(
        P.speed.power_margin * A.power_limit)


@pytest.mark.parametrize(("q", "v", "pa", "pb"), [
    (1, 0.15, 147 * BAR, 3 * BAR),    # Q1 against -45 kN
    (3, -0.15, 3 * BAR, 223 * BAR),   # Q3 against +45 kN
])
def test_power_limited_request_is_what_the_limited_speed_delivers(
        q: int, v: float, pa: float, pb: float) -> None:
    """The controller's request clamp (v_max_power) and the speed sync's clamp agree: the
    clamped request asks for exactly the limited speed, with leakage and compression."""
    from eha_ctrl.boundaries import v_max_power

    area = A.area_piston if q in (1, 4) else A.area_annulus
    v_lim = v_max_power(A, area, pa - pb, P.speed.power_margin, 1 if v > 0 else -1)
    assert v_lim < abs(v)
    out = _w(q, v_lim if v > 0 else -v_lim, pa, pb)
    assert abs(out.speed) == pytest.approx(abs(_w(q, v, pa, pb).speed), rel=1e-6)
    # what that speed delivers into the chamber, with the leakage and the compression
    dp = abs(pa - pb)
    q_ch = (D * abs(out.speed) - A.pump_leakage * dp) * (1.0 - dp / A.bulk_modulus)
    assert q_ch / area == pytest.approx(v_lim, rel=1e-6)


def test_torque_limit_follows_the_measured_pressure() -> None:
    sp = P.speed
    cap = min(A.peak_torque, pump_torque(A, sp.p_max) + sp.torque_reserve)

    def expected(dp: float) -> float:
        return min(cap, max(sp.torque_min, pump_torque(A, dp) + sp.torque_reserve))

    low = _w(1, 0.05, 10 * BAR, 3 * BAR).torque_limit
    mid = _w(1, 0.05, 60 * BAR, 3 * BAR).torque_limit
    assert low == pytest.approx(expected(7 * BAR))
    assert mid == pytest.approx(expected(57 * BAR))
    assert low < mid <= cap  # rises with the measured pressure, never above the cap
    assert _w(1, 0.05, 400 * BAR, 3 * BAR).torque_limit == pytest.approx(cap)


@pytest.mark.parametrize("port_a", [True, False])
def test_prepress_turns_the_pump_towards_the_port(port_a: bool) -> None:
    out = ss.step(SpeedState(), SpeedInputs(Motor.PREPRESS, 0, 0.0, 3 * BAR, 3 * BAR, 0.0,
                                            50 * BAR, port_a), P, DT)[1]
    assert (out.speed > 0) == port_a
    assert abs(out.speed) <= ss.PREPRESS_MAX_SPEED


def test_zero_mode_only_makes_up_leakage() -> None:
    out = _w(0, 0.0, 100 * BAR, 3 * BAR, Motor.ZERO)
    assert out.speed == pytest.approx(A.pump_leakage * 97 * BAR / D)


@pytest.mark.parametrize("left", [1.0, 0.4, 0.0])
def test_rundown_mode_makes_up_the_fraction_of_the_leakage_left(left: float) -> None:
    st = SpeedState(v_cmd=0.0)
    out = ss.step(st, SpeedInputs(Motor.RUNDOWN, 0, left, 3 * BAR, 100 * BAR, 0.0, 0.0),
                  P, DT)[1]
    assert out.speed == pytest.approx(-left * A.pump_leakage * 97 * BAR / D)


def _learn(k_true: float, mode: Motor, v: float, pa: float, pb: float, seconds: float,
           st: SpeedState | None = None) -> SpeedState:
    """Periods in which the drive turns the pump as a unit of leakage ``k_true`` needs:
    the measured speed closes the flow balance with the measured rod velocity ``v``."""
    st = st if st is not None else SpeedState()
    dp = pa - pb
    q = ss.high_area(P, 1) * v
    if q * dp > 0.0:
        q /= 1.0 - abs(dp) / A.bulk_modulus
    w = (q + k_true * dp) / D
    for _ in range(int(round(seconds / DT))):
        st, _, _ = ss.step(st, SpeedInputs(mode, 1, v, pa, pb, 0.0, pa, speed_meas=w,
                                           v_meas=v), P, DT)
    return st


def test_leakage_estimate_follows_the_unit_in_follow_and_in_prepress() -> None:
    sp = P.speed
    for factor in (0.5, 2.0, 3.0):
        k_true = factor * A.pump_leakage
        st = _learn(k_true, Motor.FOLLOW, 0.08, 150 * BAR, 3 * BAR, 3.0)
        assert ss.leakage_of(st, P) == pytest.approx(k_true, rel=0.02), factor
        st = _learn(k_true, Motor.PREPRESS, 0.0, 150 * BAR, 3 * BAR, 1.0)
        assert ss.leakage_of(st, P) == pytest.approx(k_true, rel=0.02), factor
    # where the balance is not observable the estimate stays put
    k0 = ss.leakage_of(SpeedState(), P)
    assert k0 == A.pump_leakage
    quiet = _learn(3 * k0, Motor.FOLLOW, 0.08, 0.5 * sp.leak_min_dp + 3 * BAR, 3 * BAR, 2.0)
    assert ss.leakage_of(quiet, P) == k0  # |dp| too small
    slow = _learn(3 * k0, Motor.FOLLOW, 0.5 * sp.leak_min_velocity, 150 * BAR, 3 * BAR, 2.0)
    assert ss.leakage_of(slow, P) == k0  # |v| too small
    lo, hi = sp.leak_range
    assert ss.leakage_of(_learn(20 * k0, Motor.PREPRESS, 0.0, 150 * BAR, 3 * BAR, 2.0),
                         P) == pytest.approx(hi * k0)
    # the flow made up follows the estimate: 3x the leakage at 150 bar, 3x the make-up speed
    st = _learn(3 * k0, Motor.FOLLOW, 0.08, 150 * BAR, 3 * BAR, 3.0)
    _, out, _ = ss.step(st._replace(v_cmd=0.0), SpeedInputs(Motor.ZERO, 1, 0.0, 150 * BAR,
                                                           3 * BAR, 0.0, 0.0), P, DT)
    assert out.speed == pytest.approx(3 * k0 * 147 * BAR / D, rel=0.03)
