"""Valve backend driven by a :class:`~eha_ctrl.drives.mapping.ValveMapping` (vendor DBC).

Commands: each command message is sent every ``cycle_time`` (every n-th period), built
from the logical command (currents in the signal's unit, on/off as raw values, fixed
signals, the alive counter advanced by one per frame). Feedback: each feedback message is
decoded with cantools (``strict``) and kept with its receive time; ``feedback(now)`` gives
currents [A], Diff states, a fault if any fault signal is not ``ok`` or a fault message is
older than three of its cycles (a feedback frame whose alive counter repeats or jumps is
dropped and counted in ``drops``), and the age of the oldest message that carries a current
or Diff feedback. In lockstep the shortest-cycle feedback message completes a period
(``feed`` returns ``"VALVE_Status"`` for it).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import can

import can_db
from eha_ctrl.drives.base import DriveBackend, DriveIO, DriveSettings, ValveFeedback
from eha_ctrl.drives.mapping import ValveMapping, load_mapping
from eha_ctrl.errors import ParamError
from eha_ctrl.types import Command


class MappedValves(DriveBackend[ValveFeedback]):
    """The valve backend (see module doc)."""

    def __init__(self, io: DriveIO, mapping: ValveMapping, period: float = 1e-3) -> None:
        self.io = io
        self.map = mapping
        self.period = period
        self._by_id = {m.frame_id: m for m in mapping.messages.values()
                       if m.direction == "feedback"}
        self._msg = {m.name: mapping.db.get_message_by_name(m.name)
                     for m in mapping.messages.values()}
        self._values: dict[str, dict[str, float]] = {}
        self._t: dict[str, float] = {}
        self._counter: dict[str, int] = {}
        self._steps = 0
        self._now = 0.0
        self.completes = mapping.completes_period
        self._rx_counter: dict[str, int] = {}
        self._own = {m.frame_id for m in mapping.messages.values() if m.direction == "command"}
        self.drops = {"length": 0, "repeat": 0, "jump": 0}
        own = {m.frame_id for m in io.codec.db.messages} if hasattr(io.codec, "db") else set()
        clash = [m.name for m in mapping.messages.values() if m.frame_id in own]
        if clash:
            raise ParamError(f"ValveMapping: {mapping.source}: expected frame IDs not used by "
                             f"the project DBC, but got {clash}")

    @classmethod
    def from_settings(cls, settings: DriveSettings) -> Callable[[DriveIO], MappedValves]:
        """The factory for ``settings.valve_mapping`` (loaded and validated now)."""
        return mapped_factory(settings.valve_mapping, period=settings.period)

    def answers_sync(self, msg: can.Message) -> bool:
        """Every feedback frame of the mapping."""
        spec = self._by_id.get(msg.arbitration_id)
        return spec is not None and msg.is_extended_id == spec.is_extended

    def feed(self, msg: can.Message, now: float) -> bool | str:
        """Decode a feedback frame of the mapping (alive counter checked); True for the
        mapping's frames, "VALVE_Status" for the one that completes a period."""
        self._now = now
        spec = self._by_id.get(msg.arbitration_id)
        if spec is None or msg.is_extended_id != spec.is_extended:
            return msg.arbitration_id in self._own  # own command frames looped back: ours

        m = self._msg[spec.name]
        if len(msg.data) != m.length:
            self.drops["length"] += 1
            return True
        if spec.counter and not self._counter_ok(spec.name, spec.counter, msg.data):
            return True
        self._values[spec.name] = dict(m.decode(bytes(msg.data), decode_choices=False,  # type: ignore[arg-type]
                                                scaling=True))
        self._t[spec.name] = now
        return "VALVE_Status" if spec.name == self.completes else True

    def _counter_ok(self, name: str, signal: str, data: bytes | bytearray) -> bool:
        """Alive counter of a feedback frame: +1 (mod its range) or the frame is dropped."""
        m = self._msg[name]
        sig = m.get_signal_by_name(signal)
        ctr = int(dict(m.decode(bytes(data), decode_choices=False))[signal])  # type: ignore[arg-type]
        mod = int(sig.maximum if sig.maximum is not None else (1 << sig.length) - 1) + 1
        last = self._rx_counter.get(name)
        self._rx_counter[name] = ctr
        if last is None or (ctr - last) % mod == 1:
            return True
        self.drops["repeat" if ctr == last else "jump"] += 1
        return False

    def feedback(self, now: float) -> ValveFeedback:
        """Diff states, currents [A], fault and the age [s] of the oldest feedback message
        (see module doc)."""
        self._now = now
        fb = self.map.feedback
        used = {sm.message for sm in fb.values()}
        if any(n not in self._t for n in used):
            return ValveFeedback()
        age = max(now - self._t[n] for n in used)

        def val(key: str) -> float:
            sm = fb[key]
            return float(self._values[sm.message][sm.signal])

        def on(key: str) -> bool:
            return int(val(key)) == fb[key].on

        fault = False
        for f in self.map.faults:
            t = self._t.get(f.message)
            cyc = self.map.messages[f.message].cycle_time
            if t is None or now - t > 3.0 * cyc + 1e-9:
                fault = True
            elif int(self._values[f.message][f.signal]) != f.ok:
                fault = True
        return ValveFeedback(diff_pist=on("diff_pist"), diff_rod=on("diff_rod"),
                             i_lh_pist=val("i_lh_pist") * fb["i_lh_pist"].factor,
                             i_lh_rod=val("i_lh_rod") * fb["i_lh_rod"].factor,
                             fault=fault, age=age)

    def frames(self, cmd: Command) -> list[can.Message]:
        """The command frames due this period (advances the period count)."""
        out = []
        logical: dict[str, float | bool] = {"i_lh_pist": cmd.i_lh_pist, "i_lh_rod": cmd.i_lh_rod,
                                            "diff_pist": cmd.diff_pist, "diff_rod": cmd.diff_rod}
        for spec in self.map.messages.values():
            if spec.direction != "command":
                continue
            every = max(1, round(spec.cycle_time / self.period))
            if self._steps % every:
                continue
            m = self._msg[spec.name]
            values: dict[str, float] = {}
            for (mn, sn), v in self.map.fixed.items():
                if mn == spec.name:
                    values[sn] = v
            for key, sm in self.map.command.items():
                if sm.message != spec.name:
                    continue
                if sm.key in ("i_lh_pist", "i_lh_rod"):
                    sig = m.get_signal_by_name(sm.signal)
                    x = min(1.5, max(0.0, float(logical[key]))) / sm.factor
                    x = round(x / float(sig.scale)) * float(sig.scale)
                    values[sm.signal] = x
                else:
                    values[sm.signal] = sm.on if logical[key] else sm.off
            if spec.counter:
                sig = m.get_signal_by_name(spec.counter)
                top = int(sig.maximum if sig.maximum is not None else (1 << sig.length) - 1)
                c = self._counter.get(spec.name, -1) + 1
                c = 0 if c > top else c
                self._counter[spec.name] = c
                values[spec.counter] = c
            data = m.encode(values, scaling=True, padding=False, strict=True)
            out.append(can.Message(arbitration_id=spec.frame_id, is_extended_id=spec.is_extended,
                                   data=data, is_fd=False))
        self._steps += 1
        return out

    def send(self, cmd: Command, now: float) -> None:
        """The command frames due this period, on the valve bus."""
        for f in self.frames(cmd):
            self.io.valve_bus.send(f)

    def start(self, now: float) -> None:
        """Restart the period count (the command messages' cycles)."""
        self._steps = 0


def mapped_factory(path: str | Path, period: float = 1e-3) -> Callable[[DriveIO], MappedValves]:
    """A ``BusIO`` valve-backend factory; the mapping is loaded and validated now."""
    mapping = load_mapping(path, period=period)

    def make(io: DriveIO) -> MappedValves:
        return MappedValves(io, mapping, period)

    return make


def example_mapping() -> Path:
    """The shipped example: ``can_db/vendor/valve_j1939.toml``."""
    return Path(can_db.__file__).resolve().parent / "vendor" / "valve_j1939.toml"

