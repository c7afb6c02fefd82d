"""The host side over a bus: drive a test case in lockstep, record every frame.

For each control period k the runner sends the motion request and the rig
force set-point of period k, then ``HOST_Sync(k)``; the rig advances its plant
one period and publishes sensors; the controller answers with its commands;
the runner waits for both command frames before the next SYNC. A recorder on
the runner's bus keeps every frame (its own included).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np

from eha_ctrl.errors import EhaError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter

#: the controller's answer to one SYNC in lockstep (it sends its status every period there)
COMMAND_FRAMES = ("CTRL_InverterCmd", "CTRL_ValveCmd", "CTRL_Status")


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
                 listeners: Sequence[can.Listener] = (), answer_timeout: float = 5.0) -> None:
        self.bus = bus
        self.codec = codec if codec is not None else Codec()
        self.tx = Transmitter(bus, self.codec)
        self.listeners = list(listeners)
        self.timeout = answer_timeout
        self._ids = {self.codec.message(n).frame_id: n for n in COMMAND_FRAMES}
        self.frames = 0

    def _send(self, name: str, signals: dict[str, float | int]) -> None:
        msg = self.tx.frame(name, signals)
        msg.timestamp = time.time()
        self.bus.send(msg)
        for lst in self.listeners:
            lst.on_message_received(msg)

    def run(self, profile: HostProfile, *, stop: threading.Event | None = None) -> int:
        """Run every period of ``profile``; returns the number of periods done."""
        for k in range(len(profile)):
            if stop is not None and stop.is_set():
                return k
            x = float(profile.x[k])
            self._send("HOST_MotionReq", {
                "MotReq_Mode": 0 if math.isnan(x) else 1,
                "MotReq_Enable": 1,
                "MotReq_ResetHold": 0,
                "MotReq_Velocity": float(profile.v[k]),
                "MotReq_Position": 0.0 if math.isnan(x) else x,
            })
            self._send("HOST_RigForceReq", {"RigForce_Enable": 1,
                                            "RigForce_Force": float(profile.force[k])})
            self._send("HOST_Sync", {"Sync_Counter": k})
            waiting = set(COMMAND_FRAMES)
            deadline = time.monotonic() + self.timeout
            while waiting:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise LockstepTimeout(
                        f"lockstep period {k}: expected {sorted(waiting)} from the controller "
                        f"within {self.timeout} s, but got none"
                    )
                msg = self.bus.recv(timeout=left)
                if msg is None:
                    continue
                self.frames += 1
                for lst in self.listeners:
                    lst.on_message_received(msg)
                name = self._ids.get(msg.arbitration_id)
                if name is not None:
                    waiting.discard(name)
        return len(profile)
