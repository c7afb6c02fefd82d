"""Fault injection at the message level, and a drive-side guard against a second sender.

:class:`FaultyRigNodes` is :class:`~firmware_model.nodes.RigNodes` with faults applied to
what the rig's devices put on the bus and to what they accept from it:

========== ===========================================================================
kind       effect on the frames of ``target`` (a message name, or a node: SENS, INV, VALVE)
========== ===========================================================================
timeout    the message is not sent (its stream stops)
stuck      the signal values freeze at their last value; counter and CRC keep running
value      ``signal`` is sent as ``value`` [SI] (a plausible-looking but wrong reading)
raw        ``signal`` carries the raw integer ``value`` (outside the DBC range), resealed
repeat     the alive counter repeats the previous frame's counter (CRC valid)
jump       the alive counter advances by ``value`` (default 5) instead of 1 (CRC valid)
crc        the CRC byte is inverted
busoff     every frame of the node stops, and the node ignores what it receives
device     plant-level fault bits ``bits`` (``firmware_model.slots.FAULT_*``) are set
force      the load rig's force set-point runs away to ``value`` [N] (a rig fault, beyond
           what the host may request on the bus)
========== ===========================================================================

Each :class:`Injection` is active on ``start <= t < end`` [s] of simulated time.

:class:`GuardedRigNodes` adds the check a drive needs against spoofing and replay
(:class:`SourceGuard`): the 4-bit alive counter alone lets a foreign frame through
whenever its counter happens to be the next one (1 time in 16 for a replayed log). The
guard decides once per period: a command message that arrived more than once with a
valid CRC in one period has two sources, so none of its frames of that period is used;
E2E anomalies (bad CRC, repeat, jump, two sources) within a sliding window trip the
drive (torque off, valves de-energised) until the window is clean again.

>>> from firmware_model.faults import Injection
>>> Injection("timeout", "SENS_Pressures", 0.1, 0.2).active(0.15)
True
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import can
import numpy as np

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import COUNTER_MODULO, Verdict
from eha_ctrl.io.guard import GuardParams, SourceGuard
from firmware_model import slots as L
from firmware_model.nodes import INVERTER_CMD, VALVE_CMD, RigNodes

__all__ = ["FaultyRigNodes", "GuardParams", "GuardedRigNodes", "Injection", "SourceGuard"]

KINDS = ("timeout", "stuck", "value", "raw", "repeat", "jump", "crc", "busoff", "device",
         "force")

#: the messages each device node sends, and the command it receives
NODE_TX = {
    "SENS": ("SENS_Pressures", "SENS_Motion"),
    "INV": ("INV_Status",),
    "VALVE": ("VALVE_Status",),
}
NODE_RX = {"INV": INVERTER_CMD, "VALVE": VALVE_CMD}


@dataclass(frozen=True)
class Injection:
    """One fault, active on ``start <= t < end`` [s] (see the module table)."""

    kind: str
    target: str = ""
    start: float = 0.0  # [s]
    end: float = math.inf  # [s]
    signal: str = ""
    value: float = math.nan
    bits: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"injection kind: expected one of {KINDS}, but got {self.kind!r}")
        if not self.start < self.end:
            raise ValueError(f"injection {self.kind}: expected start < end, but got "
                             f"{self.start} .. {self.end}")

    def active(self, t: float) -> bool:
        return self.start <= t < self.end

    def messages(self) -> tuple[str, ...]:
        """Message names this injection acts on."""
        return NODE_TX.get(self.target, (self.target,))


def _set_raw(codec: Codec, name: str, data: bytes, signal: str, raw: int) -> bytes:
    """``data`` with the raw bits of little-endian ``signal`` replaced by ``raw``."""
    sig = codec.message(name).get_signal_by_name(signal)
    word = int.from_bytes(data, "little")
    mask = ((1 << sig.length) - 1) << sig.start
    word = (word & ~mask) | ((int(raw) << sig.start) & mask)
    return word.to_bytes(len(data), "little")


class FaultyRigNodes(RigNodes):
    """:class:`RigNodes` with :class:`Injection` faults (see module doc)."""

    def __init__(self, bus: object, injections: Sequence[Injection] = (), **kw: object) -> None:
        super().__init__(bus, **kw)  # type: ignore[arg-type]
        self.injections = list(injections)
        self.t = 0.0  # simulated time of the period being built [s]
        self._frozen: dict[str, np.ndarray] = {}
        self._last_ctr: dict[int, int] = {}
        self.injected: Counter[str] = Counter()  # frames touched, per kind

    def _active(self, kinds: Iterable[str]) -> list[Injection]:
        ks = set(kinds)
        return [i for i in self.injections if i.kind in ks and i.active(self.t)]

    def on_frame(self, msg: can.Message) -> str | None:
        for inj in self._active(("busoff",)):
            rx = NODE_RX.get(inj.target)
            if rx is not None and self._ids.get(msg.arbitration_id) == rx:
                self.injected["busoff"] += 1
                return None  # a bus-off node does not receive either
        return super().on_frame(msg)

    def command(self) -> np.ndarray:
        c = super().command()
        for inj in self._active(("device",)):
            c[L.C_FAULT] = float(int(c[L.C_FAULT]) | inj.bits)
        for inj in self._active(("force",)):
            c[L.C_FORCE] = inj.value
        return c

    def frames(self, meas: np.ndarray, sim_time: float) -> list[can.Message]:
        m = self._freeze(meas)
        out = super().frames(m, sim_time)
        return [f for f in (self._mutate(f) for f in out) if f is not None]

    def _freeze(self, meas: np.ndarray) -> np.ndarray:
        """Measurements with the columns of stuck messages frozen at their onset value."""
        stuck = {n for i in self._active(("stuck",)) for n in i.messages()}
        for n in list(self._frozen):
            if n not in stuck:
                del self._frozen[n]
        if not stuck:
            return meas
        m = meas.copy()
        cols = {"SENS_Pressures": [L.M_P_PIST, L.M_P_ROD, L.M_P_A, L.M_P_B, L.M_P_ACC],
                "SENS_Motion": [L.M_X, L.M_F_LC],
                "INV_Status": [L.M_SPEED, L.M_TORQUE, L.M_U_DC, L.M_I_DC, L.M_INV_STATE],
                "VALVE_Status": [L.M_I_LHP, L.M_I_LHR, L.M_DIFF_PIST, L.M_DIFF_ROD,
                                 L.M_VALVE_FAULT]}
        for n in stuck:
            idx = cols[n]
            if n not in self._frozen:
                self._frozen[n] = meas[idx].copy()
            m[idx] = self._frozen[n]
            self.injected["stuck"] += 1
        return m

    def _mutate(self, f: can.Message) -> can.Message | None:
        name = self._name_of(f.arbitration_id)
        fid = f.arbitration_id
        data = bytes(f.data)
        ctr = self.e2e.counter_of(fid, data)
        for inj in self._active(KINDS):
            if name not in inj.messages():
                continue
            k = inj.kind
            if k in ("timeout", "busoff"):
                self.injected[k] += 1
                return None
            if k == "value":
                info = self.codec.signals[inj.signal]
                raw = round(self.codec.to_dbc(inj.signal, inj.value) /
                            (info.resolution / info.factor))
                data = self.e2e.seal(fid, _set_raw(self.codec, name, data, inj.signal, raw), ctr)
            elif k == "raw":
                data = self.e2e.seal(fid, _set_raw(self.codec, name, data, inj.signal,
                                                   int(inj.value)), ctr)
            elif k == "repeat":
                ctr = self._last_ctr.get(fid, ctr)
                data = self.e2e.seal(fid, data, ctr)
            elif k == "jump":
                step = 5 if math.isnan(inj.value) else int(inj.value)
                ctr = (self._last_ctr.get(fid, ctr) + step) % COUNTER_MODULO
                data = self.e2e.seal(fid, data, ctr)
            elif k == "crc":
                lay = self.e2e.layouts[fid]
                b = bytearray(data)
                b[lay.crc_byte] ^= 0xFF
                data = bytes(b)
            else:
                continue
            self.injected[k] += 1
        if fid in self.e2e.layouts:
            self._last_ctr[fid] = self.e2e.counter_of(fid, data)
        if data == bytes(f.data):
            return f
        return can.Message(arbitration_id=fid, is_extended_id=f.is_extended_id, is_fd=f.is_fd,
                           bitrate_switch=f.bitrate_switch, data=data)

    def _name_of(self, frame_id: int) -> str:
        return str(self.codec.message(frame_id).name)


# ---------------------------------------------------------------------- spoofing guard
# the guard itself is the controller I/O edge's (eha_ctrl.io.guard); the drives use it too


class GuardedRigNodes(FaultyRigNodes):
    """:class:`FaultyRigNodes` whose drives use a :class:`SourceGuard` on their commands.

    A command frame is held until the period ends and applied only if the guard allows it;
    a tripped guard stops the motor (enable off) and de-energises the valves at once.
    ``applied`` records the frames whose values reached the plant (for audits).
    """

    def __init__(self, bus: object, injections: Sequence[Injection] = (),
                 guard: GuardParams | None = None, **kw: object) -> None:
        super().__init__(bus, injections, **kw)
        self.guard = SourceGuard((INVERTER_CMD, VALVE_CMD), guard)
        self._held: dict[str, tuple[can.Message, dict[str, float]]] = {}
        self.applied: list[can.Message] = []

    def on_frame(self, msg: can.Message) -> str | None:
        name = self._ids.get(msg.arbitration_id)
        if name not in (INVERTER_CMD, VALVE_CMD) or msg.is_error_frame or msg.is_remote_frame:
            return super().on_frame(msg)
        for inj in self._active(("busoff",)):
            if NODE_RX.get(inj.target) == name:
                return None
        verdict = self.rx.accept(msg.arbitration_id, msg.data)
        self.guard.saw(name, verdict)
        if verdict != Verdict.OK:
            self.drops[f"{name}:{verdict.value}"] += 1
            self.e2e_fault[name] = True
            return None
        _, v = self.codec.decode(msg.arbitration_id, msg.data)
        self._held[name] = (msg, {k: float(x) for k, x in v.items()})
        return name

    def command(self) -> np.ndarray:
        use = self.guard.end_period()
        for name in use:
            msg, v = self._held[name]
            self.applied.append(msg)
            if name == INVERTER_CMD:
                self.cmd[L.C_SPEED] = v["InvCmd_SpeedReq"]
                self.cmd[L.C_ENABLE] = v["InvCmd_Enable"]
                self.cmd[L.C_TORQUE_LIMIT] = v["InvCmd_TorqueLimit"]
                self.cmd[L.C_VALID] = 1.0
            else:
                self.cmd[L.C_I_LHP] = v["ValveCmd_LhPist"]
                self.cmd[L.C_I_LHR] = v["ValveCmd_LhRod"]
                self.cmd[L.C_DIFF_PIST] = v["ValveCmd_DiffPist"]
                self.cmd[L.C_DIFF_ROD] = v["ValveCmd_DiffRod"]
                self.cmd[L.C_VALID_VALVES] = 1.0
        self._held.clear()
        if self.guard.tripped:  # the drives' own safe state, at once
            self.cmd[[L.C_SPEED, L.C_ENABLE, L.C_I_LHP, L.C_I_LHR, L.C_DIFF_PIST,
                      L.C_DIFF_ROD]] = 0.0
            self.cmd[L.C_VALID] = 1.0
            self.cmd[L.C_VALID_VALVES] = 1.0
        return super().command()
