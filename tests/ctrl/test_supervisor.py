"""Supervisor: every stale stream drives HOLD, limits, latched HOLD left only on reset."""

from __future__ import annotations

import math

import pytest

from eha_ctrl import supervisor as sv
from eha_ctrl.supervisor import SupervisorInputs, SupervisorState
from eha_ctrl.types import Fault, Request
from tests.ctrl.helpers import BAR, P, sensors

SP = P.supervisor
DT = 1e-3


REQ = Request(0.1)


def _run(state, sens, req=REQ, n=1):
    out = ev = None
    for k in range(n):
        state, out, ev = sv.step(state, SupervisorInputs(sens, req, k * DT), P, DT)
    return state, out, ev


@pytest.mark.parametrize(
    ("field", "limit", "fault"),
    [
        ("age_pressure", SP.age_pressure, Fault.STALE_PRESSURE),
        ("age_position", SP.age_position, Fault.STALE_POSITION),
        ("age_drive", SP.age_drive, Fault.STALE_DRIVE),
        ("age_valves", SP.age_valves, Fault.STALE_VALVES),
    ],
)
def test_stale_stream_is_absent_and_drives_hold(field: str, limit: float, fault: Fault) -> None:
    _, out, _ = _run(SupervisorState(), sensors(**{field: limit * 0.99}))
    assert not out.hold
    s, out, ev = _run(SupervisorState(), sensors(**{field: limit * 1.01}))
    assert out.hold and out.faults == fault and out.v_limited == 0.0
    assert ev[0].kind == "hold"


def test_stale_request_drives_hold() -> None:
    _, out, _ = _run(SupervisorState(), sensors(), Request(0.1, age=SP.age_request * 1.5))
    assert out.hold and out.faults == Fault.STALE_REQUEST


def test_nan_is_implausible() -> None:
    _, out, _ = _run(SupervisorState(), sensors(p_rod=math.nan))
    assert out.faults & Fault.IMPLAUSIBLE


def test_overpressure_is_debounced() -> None:
    high = sensors(p_rod=SP.p_max + BAR)
    n_ok = int(SP.p_max_time / DT) - 2
    s, out, _ = _run(SupervisorState(), high, n=n_ok)
    assert not out.hold
    s, out, _ = _run(s, high, n=5)
    assert out.hold and out.faults & Fault.OVERPRESSURE


@pytest.mark.parametrize(("p_acc", "fault"), [(1.0 * BAR, Fault.ACC_LOW),
                                             (10.5 * BAR, Fault.ACC_HIGH)])
def test_accumulator_limits(p_acc: float, fault: Fault) -> None:
    n = int(SP.p_acc_time / DT) + 3
    _, out, _ = _run(SupervisorState(), sensors(p_acc=p_acc), n=n)
    assert out.hold and out.faults & fault


def test_drive_fault_and_oil_temperature() -> None:
    _, out, _ = _run(SupervisorState(), sensors(inverter_state=2))
    assert out.faults & Fault.DRIVE_FAULT
    _, out, _ = _run(SupervisorState(), sensors(oil_temp=SP.t_oil_max + 1.0))
    assert out.faults & Fault.OVERTEMPERATURE


def test_hold_is_latched_and_needs_a_reset_once_the_cause_is_gone() -> None:
    s, out, _ = _run(SupervisorState(), sensors(age_pressure=1.0))
    assert out.hold
    s, out, _ = _run(s, sensors(), n=50)  # cause gone, no reset: still HOLD
    assert out.hold
    s, out, _ = _run(s, sensors(age_pressure=1.0), Request(0.0, reset=True))  # cause back
    assert out.hold
    s, out, ev = _run(s, sensors(), Request(0.0, reset=True))
    assert not out.hold and ev[0].kind == "reset"


def test_stroke_end_ramps_the_request_to_zero() -> None:
    assert sv.stroke_limit(0.1, 0.15, P) == 0.1
    assert sv.stroke_limit(0.1, SP.x_max - SP.x_slow / 2, P) == pytest.approx(0.05)
    assert sv.stroke_limit(0.1, SP.x_max + 0.001, P) == 0.0
    assert sv.stroke_limit(-0.1, SP.x_min - 0.001, P) == 0.0
    assert sv.stroke_limit(-0.1, SP.x_max + 0.001, P) == -0.1  # away from the end: free
