"""Real time with the loop as the period's clock (eha_ctrl.period_sync), on a scripted bus.

The bus and the clock are stand-ins: the clock advances only when the loop waits, so the
tests check the behaviour (when the loop steps, with which ages) and never the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import can
import numpy as np
import pytest

from eha_ctrl.io.codec import Codec
from eha_ctrl.loop import INPUT_FRAMES, BusIO, ControlLoop
from eha_ctrl.params import load_params
from eha_ctrl.period_sync import check_deadline
from eha_ctrl.stepper import ControllerStep
from eha_ctrl.types import Command, Fault, Request, Sensors, Status
from firmware_model import slots as L
from firmware_model.nodes import RigNodes

PERIOD = 1e-3
CODEC = Codec()
SYNC_ID = CODEC.message("HOST_Sync").frame_id


class Clock:
    """A monotonic clock [s] that moves only when the scripted bus waits."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class ScriptedBus:
    """Frames due at given times; ``respond(msg, t)`` schedules answers to sent frames.

    ``timeouts`` records every ``recv`` timeout; a poll (timeout 0) that finds nothing moves
    the clock by ``poll_cost`` [s] (a busy-polling loop needs a poll that takes time), a
    frame read by ``frame_cost`` [s] (the receive path's work)."""

    def __init__(self, clock: Clock, poll_cost: float = 0.0, frame_cost: float = 0.0) -> None:
        self.clock = clock
        self.poll_cost = poll_cost
        self.frame_cost = frame_cost
        self.due: list[tuple[float, can.Message]] = []
        self.sent: list[tuple[float, can.Message]] = []
        self.respond: Callable[[can.Message, float], None] | None = None
        self.timeouts: list[float | None] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self.clock.t, msg))
        if self.respond is not None:
            self.respond(msg, self.clock.t)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self.timeouts.append(timeout)
        end = self.clock.t + (timeout or 0.0)
        self.due.sort(key=lambda x: x[0])
        if self.due and self.due[0][0] <= end:
            t, msg = self.due.pop(0)
            self.clock.t = max(self.clock.t, t) + self.frame_cost
            return msg
        self.clock.t = end if timeout else self.clock.t + self.poll_cost
        return None


def _meas() -> np.ndarray:
    m = np.zeros(L.NM)
    m[[L.M_P_PIST, L.M_P_ROD, L.M_P_A, L.M_P_B, L.M_P_ACC]] = (30e5, 20e5, 30e5, 6e5, 6e5)
    m[L.M_X] = 0.1
    m[L.M_INV_STATE] = 1.0
    return m


class Sensors_:
    """Answers each HOST_Sync with the rig nodes' four frames, ``delay(k, name)`` [s] after it
    (None: that frame of period k is not sent)."""

    def __init__(self, bus: ScriptedBus, delay: Callable[[int, str], float | None]) -> None:
        self.bus = bus
        self.delay = delay
        self.nodes = RigNodes(None, rig_state_every=10**9)
        self.k = 0
        bus.respond = self

    def __call__(self, msg: can.Message, t: float) -> None:
        if msg.arbitration_id != SYNC_ID:
            return
        self.k += 1
        for f in self.nodes.frames(_meas(), 0.0):
            d = self.delay(self.k, CODEC.message(f.arbitration_id).name)
            if d is not None:
                self.bus.due.append((t + d, f))


def _loop(delay: Callable[[int, str], float | None], sync: float | None = 0.6,
          busy_poll: bool = False
          ) -> tuple[ControlLoop, ScriptedBus, list[tuple[float, Sensors, Status]]]:
    clock = Clock()
    bus = ScriptedBus(clock, poll_cost=2e-6 if busy_poll else 0.0)
    Sensors_(bus, delay)
    io = BusIO(bus, CODEC)  # type: ignore[arg-type]
    ctrl = ControllerStep(load_params())
    seen: list[tuple[float, Sensors, Status]] = []

    def step(s: Sensors, r: Request, t: float) -> tuple[Command, Status]:
        cmd, status = ctrl(s, r, t)
        seen.append((clock(), s, status))
        return cmd, status

    loop = ControlLoop(io, step, period=PERIOD, clock=clock, period_sync=sync,
                       busy_poll=busy_poll)
    return loop, bus, seen


def _names(bus: ScriptedBus) -> list[str]:
    return [CODEC.message(m.arbitration_id).name for _, m in bus.sent]


def test_steps_as_soon_as_the_set_is_complete() -> None:
    gaps = {"INV_Status": 50e-6, "VALVE_Status": 80e-6, "SENS_Pressures": 110e-6,
            "SENS_Motion": 140e-6}
    loop, bus, seen = _loop(lambda k, name: gaps[name])
    loop.run_realtime(duration=20 * PERIOD)
    syncs = [t for t, m in bus.sent if m.arbitration_id == SYNC_ID]
    assert len(syncs) == len(seen) >= 19
    for t_sync, (t_step, s, _) in zip(syncs, seen, strict=False):
        assert t_step == pytest.approx(t_sync + 140e-6, abs=1e-9)  # at the set's last frame
        assert s.age_pressure == pytest.approx(30e-6, abs=1e-9)  # pressures came 30 µs before
        assert s.age_drive == pytest.approx(90e-6, abs=1e-9)
    # the period: SYNC, then the commands right after the step
    names = _names(bus)
    first = names.index("HOST_Sync")
    assert names[first:first + 3] == ["HOST_Sync", "CTRL_InverterCmd", "CTRL_ValveCmd"]
    summary = loop.stats.summary()
    assert summary["steps_at_deadline"] == 0 and summary["overruns"] == 0
    assert [m.data for _, m in bus.sent if m.arbitration_id == SYNC_ID][:2] == [
        bytearray((1).to_bytes(4, "little")), bytearray((2).to_bytes(4, "little"))]


def test_a_late_stream_steps_at_the_deadline_with_its_true_age() -> None:
    # from period 5 on the pressures come after the deadline (0.8 of the period)
    def delay(k: int, name: str) -> float | None:
        return 0.8 * PERIOD if (name == "SENS_Pressures" and k >= 5) else 100e-6

    loop, bus, seen = _loop(delay)
    loop.run_realtime(duration=12 * PERIOD)
    syncs = [t for t, m in bus.sent if m.arbitration_id == SYNC_ID]
    t_step, s, _ = seen[6]  # period 7: the last pressures came at 0.8 of period 6
    assert t_step == pytest.approx(syncs[6] + 0.6 * PERIOD, abs=1e-9)
    assert s.age_pressure == pytest.approx(0.8 * PERIOD, abs=1e-9)
    assert math.isfinite(s.p_pist)  # 0.8 ms old: fresh for the supervisor, used
    assert not seen[6][2].faults & Fault.STALE_PRESSURE
    assert loop.stats.inputs is not None
    assert loop.stats.inputs.missing["SENS_Pressures"] == len(seen) - 4


def test_a_missing_stream_is_stale_and_holds() -> None:
    # the pressure node goes silent after period 3
    loop, bus, seen = _loop(lambda k, name: None if (name == "SENS_Pressures" and k > 3)
                            else 100e-6)
    loop.run_realtime(duration=12 * PERIOD)
    ages = [s.age_pressure for _, s, _ in seen]
    t_last = seen[2][0] - seen[2][1].age_pressure  # the last pressure frame's receive time
    for t_step, s, _ in seen[3:]:
        assert s.age_pressure == pytest.approx(t_step - t_last, abs=1e-9)  # true age, growing
    assert ages[-1] > load_params().supervisor.age_pressure
    status = seen[-1][2]
    assert status.hold and status.faults & Fault.STALE_PRESSURE
    assert loop.stats.inputs is not None and loop.stats.inputs.at_deadline == len(seen) - 3


def test_the_deadline_is_inside_the_period() -> None:
    with pytest.raises(ValueError, match="expected 0 < value < 1, but got 1.2"):
        check_deadline(1.2)


def test_every_input_frame_is_in_the_set() -> None:
    assert set(INPUT_FRAMES) == {"SENS_Pressures", "SENS_Motion", "INV_Status", "VALVE_Status"}


@pytest.mark.parametrize("own_bus", [True, False])
def test_cia402_sync_at_the_period_start(own_bus: bool) -> None:
    """A CiA 402 drive on a bus of its own gets the DLC-0 SYNC at the period's start; on the
    machine bus HOST_Sync is its SYNC (no second one); the backend then stops producing
    the SYNC after its RPDO."""
    pytest.importorskip("canopen")
    from eha_ctrl.drives.cia402 import cia402_factory

    clock = Clock()
    machine = ScriptedBus(clock)
    drive = ScriptedBus(clock) if own_bus else machine
    io = BusIO(machine, CODEC, drive_bus=drive if own_bus else None,  # type: ignore[arg-type]
               inverter=cia402_factory(node_id=5, sync_producer=True))
    io.send_sync(1, clock())
    syncs = [m for _, m in drive.sent if m.arbitration_id == SYNC_ID]
    assert [len(m.data) for m in syncs] == ([0] if own_bus else [4])
    assert io.inverter._sync_at_start  # type: ignore[attr-defined]


def test_a_held_up_loop_skips_the_missed_ticks() -> None:
    loop, bus, seen = _loop(lambda k, name: 100e-6)
    step = loop.step
    clock = loop.clock

    def slow(s: Sensors, r: Request, t: float) -> tuple[Command, Status]:
        if len(seen) == 5:
            clock.t += 3.5 * PERIOD  # type: ignore[attr-defined]  # held up once
        return step(s, r, t)

    loop.step = slow
    loop.run_realtime(duration=20 * PERIOD)
    syncs = [t for t, m in bus.sent if m.arbitration_id == SYNC_ID]
    gaps = np.diff(syncs) / PERIOD
    # held up 3.6 periods after SYNC 6: two ticks skipped, the third 0.6 late, then on time
    assert np.allclose(gaps, [1.0] * 5 + [3.6, 0.4] + [1.0] * (len(gaps) - 7))
    assert loop.stats.overruns == 3  # the held-up period and the two ticks skipped
    assert max(s.age_pressure for _, s, _ in seen) < 0.2 * PERIOD  # every step on its set


@pytest.mark.parametrize("sync", [0.6, None], ids=["period_sync", "tick"])
def test_frames_waiting_at_the_start_are_read_before_the_first_tick(sync: float | None) -> None:
    # 300 frames waited in the socket while the process started; each takes 30 us to read
    # (9 ms in all). Read inside the first period, they skipped seven ticks.
    loop, bus, seen = _loop(lambda k, name: 100e-6, sync=sync)
    bus.frame_cost = 30e-6
    nodes = RigNodes(None, rig_state_every=10**9)
    t_start = loop.clock()
    for _ in range(75):
        bus.due.extend((t_start - 0.5, f) for f in nodes.frames(_meas(), 0.0))
    loop.run_realtime(duration=20 * PERIOD)
    assert loop.stats.backlog_frames == 300
    assert loop.stats.overruns == 0 and loop.stats.max_lateness_s < 0.2 * PERIOD
    if sync is not None:
        assert loop.stats.inputs is not None and loop.stats.inputs.skipped_ticks == 0
        first_sync = next(t for t, m in bus.sent if m.arbitration_id == SYNC_ID)
        assert first_sync == pytest.approx(t_start + 300 * 30e-6 + PERIOD)
    assert len(seen) >= 19


def _make_step_5_late(loop: ControlLoop, seen: list[tuple[float, Sensors, Status]]) -> None:
    """The sixth step's commands go out 1.2 periods after it began."""
    step = loop.step
    clock = loop.clock

    def slow(s: Sensors, r: Request, t: float) -> tuple[Command, Status]:
        if len(seen) == 5:
            clock.t += 1.2 * PERIOD  # type: ignore[attr-defined]  # this step's commands late
        return step(s, r, t)

    loop.step = slow


def test_an_overrun_is_a_late_command_not_the_work_after_it() -> None:
    loop, bus, seen = _loop(lambda k, name: 100e-6)
    send = bus.send

    def slow_status(msg: can.Message, timeout: float | None = None) -> None:
        send(msg, timeout)
        if msg.arbitration_id == CODEC.message("CTRL_Status").frame_id:
            bus.clock.t += 1.2 * PERIOD  # the status frame's work runs past the next tick

    bus.send = slow_status  # type: ignore[method-assign]
    loop.run_realtime(duration=30 * PERIOD)
    status = [t for t, m in bus.sent if m.arbitration_id == CODEC.message("CTRL_Status").frame_id]
    assert len(status) >= 3
    assert loop.stats.overruns == 0  # every period's commands went out before the next tick

    loop, bus, seen = _loop(lambda k, name: 100e-6)
    _make_step_5_late(loop, seen)
    loop.run_realtime(duration=30 * PERIOD)
    assert loop.stats.overruns == 1 and loop.stats.inputs is not None
    assert loop.stats.inputs.late_steps == 1


def test_on_the_clock_tick_an_overrun_is_a_late_command_too() -> None:
    """``period_sync = false`` (steps on the loop's own tick): the same rule."""
    loop, bus, seen = _loop(lambda k, name: 100e-6, sync=None)
    _make_step_5_late(loop, seen)
    loop.run_realtime(duration=30 * PERIOD)
    assert len(seen) >= 29
    assert loop.stats.overruns == 1  # the late one; the next step starts 0.2 periods late


@pytest.mark.parametrize("sync", [0.6, None])
def test_busy_polling_never_sleeps_and_steps_as_the_sleeping_loop(sync: float | None) -> None:
    """``busy_poll``: every wait polls (``recv(timeout=0)``), and the loop steps when the
    sleeping one does, within one poll: on the set's last frame, or at the deadline for a
    late stream (from period 5 on), and on the tick with ``period_sync = false``."""
    def delay(k: int, name: str) -> float | None:
        late = name == "SENS_Pressures" and k >= 5
        return 0.8 * PERIOD if late else {"INV_Status": 50e-6, "VALVE_Status": 80e-6,
                                          "SENS_Pressures": 110e-6, "SENS_Motion": 140e-6}[name]

    runs = {}
    for poll in (False, True):
        loop, bus, seen = _loop(delay, sync=sync, busy_poll=poll)
        loop.run_realtime(duration=12 * PERIOD)
        runs[poll] = (loop, bus, seen)
    (sleeping, bus_s, seen_s), (polling, bus_p, seen_p) = runs[False], runs[True]
    assert bus_p.timeouts and set(bus_p.timeouts) == {0.0}  # never a wait inside recv
    assert any(t for t in bus_s.timeouts)  # the sleeping loop did wait inside recv
    assert len(seen_p) == len(seen_s) >= 11
    for (t_p, s_p, st_p), (t_s, s_s, st_s) in zip(seen_p, seen_s, strict=True):
        # within two polls, and one more: the start's look for waiting frames (an empty
        # poll) sets the polling loop's grid one poll later
        assert t_p == pytest.approx(t_s, abs=3 * bus_p.poll_cost)
        assert s_p.age_pressure == pytest.approx(s_s.age_pressure, abs=2 * bus_p.poll_cost)
        assert st_p.phase == st_s.phase and st_p.faults == st_s.faults
    assert polling.stats.overruns == sleeping.stats.overruns == 0
    if sync is not None:
        assert polling.stats.inputs is not None and sleeping.stats.inputs is not None
        assert polling.stats.inputs.at_deadline == sleeping.stats.inputs.at_deadline >= 6
