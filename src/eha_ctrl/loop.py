"""The thin I/O loop around the pure controller: read -> step -> write.

:class:`BusIO` turns the receive store into the controller's inputs (every
stream with its age; a stream never received has an infinite age, i.e. is
absent) and its outputs into command and status frames. :class:`ControlLoop`
schedules the step:

- real time: against absolute deadlines (``due += period``), counting overruns
  instead of drifting; with ``period_sync`` the loop is the period's clock: it sends
  ``HOST_Sync`` at each tick and steps once the period's inputs are in, at the latest at
  a deadline inside the period (:mod:`eha_ctrl.period_sync`);
- lockstep: one step per ``HOST_Sync``, once the period's sensor and drive
  frames have arrived (deterministic over any bus).

The step itself is any ``step(sensors, request, t) -> (command, status)``. The drive
backends (own protocol by default) are in :mod:`eha_ctrl.drives`; the process set-up
(real-time scheduling, systemd notification) in :mod:`eha_ctrl.process`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from eha_ctrl.drives.base import (
    DriveBackend,
    DriveFeedback,
    FrameSource,
    InverterFactory,
    ValveFactory,
    ValveFeedback,
)
from eha_ctrl.drives.buses import MergedReader
from eha_ctrl.drives.own import (
    OwnInverter,
    OwnValves,
    inverter_command_signals,
    valve_command_signals,
)
from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.guard import GuardParams, RequestGuard
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.period_sync import SyncStats, read_backlog, run_period_sync
from eha_ctrl.speed_sync import LIMIT_POWER, LIMIT_SPEED
from eha_ctrl.types import HOLD_TORQUE_LIMIT, Command, Fault, Request, Sensors, Status

__all__ = [
    "HOLD_COMMAND", "INPUT_FRAMES", "BusIO", "ControlLoop", "DriveBackend", "DriveFeedback",
    "LoopStats", "StepFn", "ValveFeedback", "inverter_command_signals",
    "valve_command_signals",
]

StepFn = Callable[[Sensors, Request, float], tuple[Command, Status]]

#: the frames one period of inputs consists of (lockstep waits for all of them)
INPUT_FRAMES = ("SENS_Pressures", "SENS_Motion", "INV_Status", "VALVE_Status")
#: the safe state's command (motor to zero speed, LH valves closed, Diff valves off)
HOLD_COMMAND = Command(speed=0.0, enable=True, torque_limit=HOLD_TORQUE_LIMIT)

#: CTRL_Status fault bits from Fault
FAULT_SIGNALS = {
    "CtrlSt_FltInputStale": Fault.STALE_PRESSURE | Fault.STALE_POSITION | Fault.STALE_DRIVE
    | Fault.STALE_VALVES | Fault.STALE_REQUEST | Fault.SYNC_TIMEOUT,
    "CtrlSt_FltInverter": Fault.DRIVE_FAULT,
    "CtrlSt_FltValve": Fault.VALVE_FAULT,
    "CtrlSt_FltSensor": Fault.IMPLAUSIBLE,
    "CtrlSt_FltPressure": Fault.OVERPRESSURE,
    "CtrlSt_FltAccu": Fault.ACC_LOW | Fault.ACC_HIGH,
    "CtrlSt_FltTemp": Fault.OVERTEMPERATURE,
}


def _age(store_age: float | None) -> float:
    return math.inf if store_age is None else store_age


class BusIO:
    """Receive store -> controller inputs, controller outputs -> frames."""

    def __init__(self, bus: can.BusABC, codec: Codec | None = None, *,
                 inverter: InverterFactory | None = None, valves: ValveFactory | None = None,
                 drive_bus: can.BusABC | None = None,
                 valve_bus: can.BusABC | None = None,
                 source_guard: GuardParams | None = None, bus_echoes: bool = False) -> None:
        """``inverter``/``valves``: backend factories ``f(io) -> backend`` (default: own DBC).

        ``source_guard``: switch on the receive path's guard against a second sender of the
        host's request (:mod:`eha_ctrl.io.guard`); the loop closes its period before every
        step, a tripped guard makes the request absent (HOLD). ``bus_echoes``: the bus hands
        this node its own frames back (python-can ``udp_multicast``; SocketCAN does not), so
        the guard must not take them for another sender's; without a guard they are dropped
        by ID before any decoding (counted as ``own_echo``).

        ``drive_bus``: a bus of their own for the drive backends' frames (the inverter
        sends on ``self.drive_bus``, the valve driver on ``self.valve_bus``; both are
        ``bus`` if not given); ``valve_bus``: the valve driver's, if apart from the
        inverter's. The loop then reads every bus through
        :class:`eha_ctrl.drives.buses.MergedReader` (``self.reader``).
        """
        self.bus = bus
        self.drive_bus = drive_bus if drive_bus is not None else bus
        self.valve_bus = valve_bus if valve_bus is not None else self.drive_bus
        self.reader: FrameSource = bus
        buses = [bus] + [b for b in (drive_bus, valve_bus) if b is not None and b is not bus]
        if len(buses) > 1:
            self.reader = MergedReader(buses)
        self.codec = codec if codec is not None else Codec()
        guard = RequestGuard(self.codec, source_guard) if source_guard is not None else None
        self.rx = Receiver(self.codec, guard=guard)
        self.tx = Transmitter(bus, self.codec, self.rx.e2e.e2e)
        if guard is not None and bus_echoes:
            self.tx.on_sent = guard.note_sent
        #: IDs of the frames this node sends, dropped on receipt (echoes without a guard)
        self.echo_ids: set[int] = set()
        if guard is None and bus_echoes:
            self.echo_ids = {m.frame_id for m in self.codec.db.messages if "CTRL" in m.senders}
        self.overruns = 0
        #: CTRL_Status with every signal 0 but the E2E ones (set by the transmitter)
        self._status_zero: dict[str, float | int] = {
            s.name: 0 for s in self.codec.message("CTRL_Status").signals
            if not s.name.endswith(("_Crc", "_Counter"))}
        self.inverter: DriveBackend[DriveFeedback] = (inverter or OwnInverter)(self)
        self.valves: DriveBackend[ValveFeedback] = (valves or OwnValves)(self)

    def fault_signals(self, message: str) -> list[str]:
        """The fault-bit signals (``*_Flt*``) of a DBC message."""
        return [s.name for s in self.codec.message(message).signals if "_Flt" in s.name]

    def feed(self, msg: can.Message, now: float) -> str | None:
        """Hand a frame to the backends, then to the receive path; the logical input it
        completes ("drive" for a backend frame that completes none), or None."""
        if msg.arbitration_id in self.echo_ids and not msg.is_extended_id:
            self.rx.drops["own_echo"] += 1
            return None
        for backend in (self.inverter, self.valves):
            got = backend.feed(msg, now)
            if got:
                return got if isinstance(got, str) else "drive"
        return self.rx.on_frame(msg, now)

    def answers_sync(self, msg: can.Message) -> bool:
        """True for a frame a node sends when it samples on SYNC: the own protocol's
        :data:`INPUT_FRAMES`, a drive backend's synchronous feedback. Judged by the ID
        alone; nothing is decoded or checked, nothing changes."""
        if msg.is_error_frame or msg.is_remote_frame or (
                msg.arbitration_id in self.echo_ids and not msg.is_extended_id):
            return False
        if self.inverter.answers_sync(msg) or self.valves.answers_sync(msg):
            return True
        if msg.is_extended_id:
            return False
        try:
            return self.codec.message(msg.arbitration_id).name in INPUT_FRAMES
        except ProtocolError:
            return False

    def sensors(self, now: float) -> Sensors:
        st = self.rx.store

        def val(name: str) -> float:
            v = st.get(name, now, math.inf)
            return math.nan if v is None else float(v)

        inv = self.inverter.feedback(now)
        vf = self.valves.feedback(now)
        return Sensors(
            p_pist=val("Press_Pist"),
            p_rod=val("Press_Rod"),
            p_a=val("Press_A"),
            p_b=val("Press_B"),
            p_acc=val("Press_Acc"),
            x=val("Motion_RodPosition"),
            speed=inv.speed,
            torque=inv.torque,
            inverter_state=inv.state,
            diff_pist_fb=vf.diff_pist,
            diff_rod_fb=vf.diff_rod,
            valve_fault=vf.fault,
            age_pressure=_age(st.age("Press_Pist", now)),
            age_position=_age(st.age("Motion_RodPosition", now)),
            age_drive=inv.age,
            age_valves=vf.age,
        )

    def request(self, now: float) -> Request:
        st = self.rx.store
        age = st.age("MotReq_Velocity", now)
        if age is None:
            return Request(v=0.0, age=math.inf)
        mode = st.get("MotReq_Mode", now, math.inf)
        x = st.get("MotReq_Position", now, math.inf)
        enable = st.get("MotReq_Enable", now, math.inf)
        v = float(st.get("MotReq_Velocity", now, math.inf) or 0.0)
        return Request(
            v=v if enable else 0.0,
            x_ref=float(x) if (mode and x is not None and enable) else math.nan,
            reset=bool(st.get("MotReq_ResetHold", now, math.inf)),
            age=age,
        )

    def send_sync(self, count: int, now: float) -> None:
        """The period's SYNC: ``HOST_Sync`` with the period count on the machine bus, then
        the backends' own start of the period (e.g. the CANopen SYNC on a drive bus)."""
        frame = self.tx.send("HOST_Sync", {"Sync_Counter": count % 2**32})
        if self.echo_ids:
            self.echo_ids.add(frame.arbitration_id)  # this node is the SYNC producer now
        self.inverter.period_start(now)
        self.valves.period_start(now)

    def send_command(self, cmd: Command, now: float = 0.0) -> None:
        self.inverter.send(cmd, now)
        self.valves.send(cmd, now)

    def send_status(self, status: Status) -> None:
        drops = self.rx.drops
        sig = dict(self._status_zero)
        sig["CtrlSt_Quadrant"] = int(status.live)
        sig["CtrlSt_Hold"] = int(status.hold)
        sig["CtrlSt_SyncPhase"] = int(status.phase) & 0xF
        sig["CtrlSt_LimSpeed"] = int(bool(status.limits & LIMIT_SPEED))
        sig["CtrlSt_LimPower"] = int(bool(status.limits & LIMIT_POWER))
        # the velocity the loops work on (the limited request)
        sig["CtrlSt_VelocityCmd"] = self.codec.clip("CtrlSt_VelocityCmd", status.v_req)
        for name, mask in FAULT_SIGNALS.items():
            sig[name] = int(bool(status.faults & mask))
        sig["CtrlSt_FltE2E"] = int(drops["crc"] + drops["jump"] > 0)
        sig["CtrlSt_DropCrc"] = min(65535, drops["crc"])
        sig["CtrlSt_DropRepeat"] = min(65535, drops["repeat"])
        sig["CtrlSt_DropJump"] = min(65535, drops["jump"])
        sig["CtrlSt_Overruns"] = min(65535, self.overruns)
        self.tx.send("CTRL_Status", sig)


@dataclass
class LoopStats:
    steps: int = 0
    overruns: int = 0
    max_lateness_s: float = 0.0
    step_time_s: list[float] = field(default_factory=list)
    reaction_s: list[float] = field(default_factory=list)
    #: with ``period_sync``: steps on the complete set and at the deadline
    inputs: SyncStats | None = None
    #: frames waiting when real time began, read before its first tick (read_backlog)
    backlog_frames: int = 0

    def summary(self) -> dict[str, float]:
        """Counts and percentiles [us] for logs and benchmarks."""
        out: dict[str, float] = {"steps": self.steps, "overruns": self.overruns,
                                 "overrun_rate_pct": 100.0 * self.overruns / max(1, self.steps),
                                 "max_lateness_us": 1e6 * self.max_lateness_s,
                                 "backlog_frames": self.backlog_frames}
        if self.inputs is not None:
            out.update(self.inputs.summary())
        for name, data in (("step", self.step_time_s), ("reaction", self.reaction_s)):
            if data:
                a = 1e6 * np.asarray(data)
                out[f"{name}_p50_us"] = float(np.percentile(a, 50))
                out[f"{name}_p99_us"] = float(np.percentile(a, 99))
        return out


class ControlLoop:
    """Schedules ``step`` on a bus (see module doc). Holds no control logic."""

    def __init__(self, io: BusIO, step: StepFn, *, period: float = 1e-3,
                 clock: Callable[[], float] = time.monotonic,
                 watchdog: Callable[[], None] | None = None,
                 keep_step_times: bool = False, period_sync: float | None = None,
                 busy_poll: bool = False) -> None:
        """``period_sync``: real time with the loop as the period's clock, stepping at the
        latest at this fraction of the period after its SYNC (None: on the clock tick);
        ``busy_poll``: real time waits by polling the reader (``recv(timeout=0)``) instead
        of sleeping in it."""
        self.io = io
        self.period_sync = period_sync
        self.busy_poll = busy_poll
        self.step = step
        self.period = period
        self.clock = clock
        self.watchdog = watchdog
        self.stop_event = threading.Event()
        self.stats = LoopStats()
        self._keep = keep_step_times
        self.last_status: Status | None = None
        self.status_every_step = False  # lockstep: a status frame every period
        self._sync_count = 0
        self._sync_seen = False
        self._pending: set[str] = set()
        #: lockstep: frames sampled on a SYNC that arrived before it (see
        #: on_message_lockstep); bounded, the oldest go first
        self._early: deque[can.Message] = deque(maxlen=64)
        #: after each step (eha_ctrl.observe.LoopObserver): reads only, must not wait
        self.observer: Callable[[int, float, Sensors, Request, Command, Status, int],
                                None] | None = None
        #: before each step, e.g. a pending parameter reload (eha_ctrl.reload)
        self.between_steps: Callable[[], None] | None = None

    def _do_step(self, now: float, t_sim: float) -> float:
        """One step at ``now`` [s, loop clock]; returns when its commands were sent [s]."""
        t0 = time.perf_counter()
        if self.between_steps is not None:
            self.between_steps()
        self.io.rx.end_period()  # the source guard's period (nothing without a guard)
        sensors = self.io.sensors(now)
        request = self.io.request(now)
        cmd, status = self.step(sensors, request, t_sim)
        self.io.send_command(cmd, now)
        sent = self.clock()
        if self._keep and math.isfinite(sensors.age_pressure):
            # sensor frame received -> command frame sent [s]
            self.stats.reaction_s.append(sent - (now - sensors.age_pressure))
        if self.status_every_step or self.stats.steps % 10 == 0:
            self.io.send_status(status)
        self.last_status = status
        if self.observer is not None:
            self.observer(self.stats.steps, t_sim, sensors, request, cmd, status,
                          self.stats.overruns)
        self.stats.steps += 1
        if self._keep:
            self.stats.step_time_s.append(time.perf_counter() - t0)
        if self.watchdog is not None and self.stats.steps % 100 == 0:
            self.watchdog()
        return sent

    def run_realtime(self, duration: float | None = None) -> LoopStats:
        """Real time until stopped or ``duration`` [s]: on the clock tick, or with
        ``period_sync`` on the period's inputs after the loop's SYNC."""
        if self.period_sync is not None:
            run_period_sync(self, INPUT_FRAMES, self.period_sync, duration)
            return self.stats
        self.stats.backlog_frames += read_backlog(self)
        t0 = self.clock()
        due = t0 + self.period
        while not self.stop_event.is_set():
            now = self.clock()
            while now < due:
                msg = self.io.reader.recv(timeout=0.0 if self.busy_poll else due - now)
                if msg is not None:
                    self.io.feed(msg, self.clock())
                now = self.clock()
            self.stats.max_lateness_s = max(self.stats.max_lateness_s, now - due)
            # an overrun: this tick's commands went out after the next tick was due (as
            # with period_sync; the work after the commands does not count)
            if self._do_step(now, due - t0) - due > self.period:
                self.stats.overruns += 1
                self.io.overruns = self.stats.overruns
            due += self.period
            if duration is not None and due - t0 > duration:
                break
        return self.stats

    def on_message_lockstep(self, msg: can.Message) -> bool:
        """Lockstep handler of one frame; True if the controller stepped.

        Time is the SYNC count times the period (not the wall clock), so ages and
        results depend on the frames alone: the same run over any bus, or with
        direct calls, gives bit-identical commands.

        A frame sampled on SYNC (:meth:`BusIO.answers_sync`) that comes between a step
        and the next SYNC is an answer to that SYNC that overtook it: a bus hands a
        frame to its receivers one after another (python-can ``virtual``, UDP
        multicast), so a sensor node may answer before this node has the SYNC. Such
        frames are held and fed after the SYNC, with its time, as if they had come after
        it.
        """
        if not self._sync_seen and self.io.answers_sync(msg):
            self._early.append(msg)
            return False
        now = self._sync_count * self.period
        name = self.io.feed(msg, now)
        if name == "HOST_Sync":
            self._sync_count += 1
            self._sync_seen = True
            self._pending = set(INPUT_FRAMES)
            now = self._sync_count * self.period
            while self._early:
                self._pending.discard(self.io.feed(self._early.popleft(), now))
        elif name in self._pending:
            self._pending.discard(name)
        if self._sync_seen and not self._pending:
            self._sync_seen = False
            self.status_every_step = True
            self._do_step(now, now)
            return True
        return False

    def run_lockstep(self, idle_timeout: float = 30.0, max_steps: int | None = None) -> LoopStats:
        """One step per SYNC, once all of INPUT_FRAMES of that period have arrived.

        Waits for the first frame as long as it takes; stops after ``idle_timeout`` [s]
        without a frame once the run has begun.
        """
        last = time.monotonic()
        started = False
        while not self.stop_event.is_set():
            msg = self.io.reader.recv(timeout=0.1)
            if msg is None:
                if started and time.monotonic() - last > idle_timeout:
                    break
                continue
            started = True
            last = time.monotonic()
            if self.on_message_lockstep(msg):
                if max_steps is not None and self.stats.steps >= max_steps:
                    break
        return self.stats

    def hold(self) -> None:
        """Send the safe state now (motor to zero speed, LH valves closed, Diff valves off)."""
        for _ in range(3):
            self.io.send_command(HOLD_COMMAND)
