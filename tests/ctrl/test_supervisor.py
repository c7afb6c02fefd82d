"""Supervisor: every stale stream drives HOLD, limits, latched HOLD left only on reset."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from eha_ctrl import supervisor as sv
from eha_ctrl.supervisor import SupervisorInputs, SupervisorState
from eha_ctrl.types import Fault, Request
from tests.ctrl.helpers import BAR, P, sensors

SP = P.supervisor
DT = 1e-3


REQ = Request(0.1)


def _live(sens, k):
    """``sens`` with one LSB (1 kPa) of sensor noise on the accumulator pressure, as a live
    stream has: a pressure frame that never changes is a frozen stream (a fault)."""
    return sens._replace(p_acc=sens.p_acc + 1e3 * (k % 2))


def _run(state, sens, req=REQ, n=1, i_lh=(0.0, 0.0)):
    out = ev = None
    for k in range(n):
        state, out, ev = sv.step(
            state, SupervisorInputs(_live(sens, k), req, k * DT, 0, *i_lh), P, DT)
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


def test_a_frozen_pressure_stream_is_implausible() -> None:
    """Every value of a live pressure frame unchanged (its counter may run on) for longer
    than frozen_time: IMPLAUSIBLE; a single new value restarts the count."""
    n = int(round(SP.frozen_time / DT))
    state = SupervisorState()
    for k in range(n):
        state, out, _ = sv.step(state, SupervisorInputs(sensors(), REQ, k * DT), P, DT)
        assert not out.hold, k
    moved = sensors(p_acc=sensors().p_acc + 1e3)
    state, out, _ = sv.step(state, SupervisorInputs(moved, REQ, n * DT), P, DT)
    assert not out.hold and state.t_frozen == 0.0
    for k in range(n + 1):
        state, out, _ = sv.step(state, SupervisorInputs(moved, REQ, k * DT), P, DT)
    assert out.hold and Fault(out.faults) == Fault.IMPLAUSIBLE


def test_a_late_pressure_frame_is_not_a_frozen_stream() -> None:
    """Periods without a new sample (the age grows) repeat the last values: they do not
    count as frozen, so with an age limit above frozen_time a late stream is only STALE once
    it is older than its limit, never IMPLAUSIBLE."""
    lax = replace(P, supervisor=replace(SP, age_pressure=3 * SP.frozen_time))
    n = int(round(2 * SP.frozen_time / DT))
    state = SupervisorState()
    for k in range(n):
        late = sensors(age_pressure=(k + 1) * DT)  # one frame, then none for n periods
        state, out, _ = sv.step(state, SupervisorInputs(late, REQ, k * DT), lax, DT)
        assert not out.hold, (k, Fault(out.faults))
    assert state.t_frozen == 0.0


@pytest.mark.parametrize("rod", [False, True])
def test_a_port_pressure_contradicting_an_open_lh_valve_is_implausible(rod: bool) -> None:
    i_full = P.actuator.lh_current_full
    i_lh = (0.0, i_full) if rod else (i_full, 0.0)
    far = sensors(p_pist=150 * BAR, p_rod=60 * BAR, p_a=150 * BAR, p_b=60 * BAR)
    far = far._replace(**({"p_b": 3 * BAR} if rod else {"p_a": 3 * BAR}))
    n_open = int(round(SP.lh_open_time / DT))
    n_deb = int(round(SP.dp_open_time / DT))
    # valve commanded closed, or not yet open long enough: a difference is normal
    _, out, _ = _run(SupervisorState(), far, n=n_open + n_deb + 5)
    assert not out.hold
    s, out, _ = _run(SupervisorState(), far, n=n_open - 1, i_lh=i_lh)
    assert not out.hold
    s, out, _ = _run(s, far, n=n_deb - 1, i_lh=i_lh)  # contradiction, not yet debounced
    assert not out.hold
    s, out, _ = _run(s, far, n=3, i_lh=i_lh)
    assert out.hold and Fault(out.faults) == Fault.IMPLAUSIBLE
    # the same difference within dp_open_max is the valve's flow loss: no fault
    near = far._replace(**({"p_b": 60 * BAR - 0.9 * SP.dp_open_max} if rod
                           else {"p_a": 150 * BAR - 0.9 * SP.dp_open_max}))
    _, out, _ = _run(SupervisorState(), near, n=n_open + n_deb + 5, i_lh=i_lh)
    assert not out.hold


def _moving(n, v, p_pist, p_a, pdot=0.0):
    """n periods of a rod moving at v [m/s], piston chamber at p_pist + pdot*t."""
    state, out = SupervisorState(), None
    for k in range(n):
        sens = _live(sensors(x=0.15 + v * k * DT, p_pist=p_pist + pdot * k * DT, p_a=p_a), k)
        state, out, _ = sv.step(state, SupervisorInputs(sens, REQ, k * DT), P, DT)
    return out


def test_a_filling_chamber_fed_from_a_low_port_is_implausible() -> None:
    """The piston chamber expands only with oil from port A (LH valve or its check valve):
    expanding at 20 mm/s with port A 145 bar below it cannot be; the same while the chamber
    pressure falls fast is decompression (the rod springing back), which is real."""
    n = 80
    assert _moving(n, 0.02, 150 * BAR, 148 * BAR) is not None
    assert not _moving(n, 0.02, 150 * BAR, 148 * BAR).hold  # fed: port above the chamber
    out = _moving(n, 0.02, 150 * BAR, 3 * BAR)
    assert out.hold and Fault(out.faults) == Fault.IMPLAUSIBLE
    assert not _moving(n, 0.02, 150 * BAR, 3 * BAR, pdot=-5 * SP.dp_fall).hold
    assert not _moving(n, 0.5 * SP.v_fill, 150 * BAR, 3 * BAR).hold  # too slow to tell


def _hold_text(sens, n: int, req=REQ) -> str:
    state, texts = SupervisorState(), []
    for k in range(n):
        state, _, ev = sv.step(state, SupervisorInputs(_live(sens, k), req, k * DT, 0), P, DT)
        texts += [e.detail for e in ev if e.kind == "hold"]
    assert len(texts) == 1, texts
    return texts[0]


def test_the_hold_event_names_the_cause_with_the_values_measured() -> None:
    n = int(max(SP.p_max_time, SP.p_acc_time) / DT) + 5
    text = _hold_text(sensors(p_rod=SP.p_max + 3 * BAR), n)
    assert text.startswith("HOLD: OVERPRESSURE: p_rod ")
    assert f"{(SP.p_max + 3 * BAR) / BAR:.1f} bar above {SP.p_max / BAR:.1f} bar" in text
    text = _hold_text(sensors(p_acc=1.0 * BAR), n)
    assert "ACC_LOW: the accumulator at 1.0 bar" in text and "lost its feed" in text
    text = _hold_text(sensors(age_position=1.0), 2)
    assert "STALE_POSITION: the position stream is 1000 ms old" in text
    text = _hold_text(sensors(p_b=math.nan), 2)
    assert "IMPLAUSIBLE: p_B not a number" in text
    text = _hold_text(sensors(inverter_state=3, age_pressure=1.0), 2)
    assert "STALE_PRESSURE" in text and "DRIVE_FAULT: the inverter reports state 3" in text
