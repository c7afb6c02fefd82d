"""The host side over a bus: drive a test case in lockstep, record every frame.

For each control period k the runner sends the motion request and the rig
force set-point of period k, then ``HOST_Sync(k)``; the rig advances its plant
one period and publishes sensors; the controller answers with its commands;
the runner waits for the controller's whole answer (its command frames and its
status) before the next SYNC. A recorder on the runner's bus keeps every frame (its
own included).

With real-drive backends the answer is other frames (:func:`answer_frames`: the CiA 402
RPDO1, the mapped valve driver's command message), and with a drive bus the runner
reads that bus as well (in kernel order, :class:`eha_ctrl.drives.buses.MergedReader`),
so the recording holds both buses.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from eha_ctrl.errors import EhaError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Request

#: the controller's answer to one SYNC in lockstep (it sends its status every period there)
COMMAND_FRAMES = ("CTRL_InverterCmd", "CTRL_ValveCmd", "CTRL_Status")

Signals = dict[str, float | int]


def period_frames(v: float, x: float, force: float, k: int,
                  reset: bool = False) -> list[tuple[str, Signals]]:
    """The host's frames of period ``k`` in sending order: the motion request (velocity
    ``v`` [m/s]; position ``x`` [m], NaN: velocity mode), the rig force set-point
    ``force`` [N] and ``HOST_Sync(k)``.

    >>> [name for name, _ in period_frames(0.1, float("nan"), -2e4, 7)]
    ['HOST_MotionReq', 'HOST_RigForceReq', 'HOST_Sync']
    """
    return [
        (MOTION_REQ, motion_request_signals(Request(v=float(v), x_ref=float(x), reset=reset))),
        ("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": float(force)}),
        ("HOST_Sync", {"Sync_Counter": int(k)}),
    ]


def answer_frames(codec: Codec, *, inverter: str = "own", valves: str = "own",
                  node_id: int = 5, period: float = 1e-3) -> dict[int, str]:
    """Frame ID -> name of what the controller sends every period in lockstep, for the
    inverter protocol ("own", "cia402") and the valve protocol ("own", "mapped:PATH")."""
    ids = {codec.message("CTRL_Status").frame_id: "CTRL_Status"}
    if inverter == "own":
        ids[codec.message("CTRL_InverterCmd").frame_id] = "CTRL_InverterCmd"
    else:
        from eha_ctrl.drives.cia402_config import cob_ids

        ids[cob_ids(node_id)["RPDO1"]] = f"RPDO1 of node {node_id}"
    if valves == "own":
        ids[codec.message("CTRL_ValveCmd").frame_id] = "CTRL_ValveCmd"
    else:
        from eha_ctrl.drives.mapping import load_mapping

        mapping = load_mapping(valves.partition(":")[2], period=period)
        for m in mapping.messages.values():
            if m.direction == "command" and round(m.cycle_time / period) == 1:
                ids[m.frame_id] = m.name
    return ids


class LockstepTimeout(EhaError, TimeoutError):
    """The controller did not answer a SYNC in time."""


@dataclass(frozen=True)
class HostProfile:
    """What the host sends every period: velocity request [m/s], position request [m]
    (NaN: velocity mode) and rig force set-point [N], one row per period."""

    v: np.ndarray
    x: np.ndarray
    force: np.ndarray

    def __len__(self) -> int:
        return len(self.v)


class BusRunner:
    """Drives a :class:`HostProfile` over ``bus`` in lockstep (see module doc)."""

    def __init__(self, bus: can.BusABC, *, codec: Codec | None = None,
                 listeners: Sequence[can.Listener] = (), answer_timeout: float = 5.0,
                 answer: Mapping[int, str] | None = None,
                 drive_bus: can.BusABC | None = None,
                 valve_bus: can.BusABC | None = None) -> None:
        """``answer``: frame ID -> name of the controller's frames of one period (default:
        the own protocol's, :data:`COMMAND_FRAMES`); ``drive_bus``, ``valve_bus``: read
        them as well."""
        self.bus = bus
        self.codec = codec if codec is not None else Codec()
        self.tx = Transmitter(bus, self.codec)
        self.listeners = list(listeners)
        self.timeout = answer_timeout
        self._ids = dict(answer) if answer is not None else {
            self.codec.message(n).frame_id: n for n in COMMAND_FRAMES}
        self.reader: Any = bus
        buses = [bus] + [b for b in (drive_bus, valve_bus) if b is not None]
        if len(buses) > 1:
            from eha_ctrl.drives.buses import MergedReader

            self.reader = MergedReader(buses)
        ch = getattr(bus, "channel", None)  # socketcan: the interface name
        self._channel: Any = ch if isinstance(ch, str | int) else None
        self.frames = 0

    def _send(self, name: str, signals: dict[str, float | int]) -> None:
        msg = self.tx.frame(name, signals)
        msg.timestamp = time.time()
        msg.channel = self._channel
        self.bus.send(msg)
        for lst in self.listeners:
            lst.on_message_received(msg)

    def run(self, profile: HostProfile, *, stop: threading.Event | None = None) -> int:
        """Run every period of ``profile``; returns the number of periods done."""
        for k in range(len(profile)):
            if stop is not None and stop.is_set():
                return k
            for name, sig in period_frames(profile.v[k], profile.x[k], profile.force[k], k):
                self._send(name, sig)
            waiting = set(self._ids.values())
            deadline = time.monotonic() + self.timeout
            while waiting:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise LockstepTimeout(
                        f"lockstep period {k}: expected {sorted(waiting)} from the controller "
                        f"within {self.timeout} s, but got none"
                    )
                msg = self.reader.recv(timeout=left)
                if msg is None:
                    continue
                self.frames += 1
                for lst in self.listeners:
                    lst.on_message_received(msg)
                got = self._ids.get(msg.arbitration_id)
                if got is not None:
                    waiting.discard(got)
        return len(profile)
