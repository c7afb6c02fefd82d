"""The host, the controller and the rig in one process, the bus replaced by direct calls.

The same three parts as over a bus (:class:`~hil.bus_runner.BusRunner`'s frames,
:class:`~eha_ctrl.loop.ControlLoop`'s lockstep handler, :class:`~hil.rig_process.RigProcess`)
exchange the same DBC frames through :class:`DirectBus`, which delivers each frame
to every other node in the order sent, as one bus does. The result is bit-identical
to a lockstep run over a real bus; it is the reference the bus tests compare with.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import BusIO, ControlLoop, StepFn
from hil.bus_runner import HostProfile
from hil.plant import Plant
from hil.rig_process import RigProcess


class DirectBus:
    """A bus stand-in: ``send`` queues a frame for every node but its sender."""

    def __init__(self, hub: _Hub, name: str) -> None:
        self.hub = hub
        self.name = name

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.hub.queue.append((self.name, msg))

    def recv(self, timeout: float | None = None) -> can.Message | None:  # pragma: no cover
        raise RuntimeError("DirectBus delivers by call, it is not polled")


class _Hub:
    def __init__(self) -> None:
        self.queue: deque[tuple[str, can.Message]] = deque()
        self.handlers: dict[str, Callable[[can.Message], object]] = {}
        self.log: list[can.Message] = []
        self.t = 0.0

    def pump(self) -> None:
        while self.queue:
            sender, msg = self.queue.popleft()
            msg.timestamp = self.t
            self.log.append(msg)
            for name, handler in self.handlers.items():
                if name != sender:
                    handler(msg)


def run_direct(profile: HostProfile, plant: Plant, step: StepFn,
               period: float = 1e-3) -> list[can.Message]:
    """Run ``profile`` in lockstep with direct calls; returns every frame in bus order."""
    codec = Codec()
    hub = _Hub()
    rig = RigProcess(DirectBus(hub, "rig"), plant)  # type: ignore[arg-type]
    loop = ControlLoop(BusIO(DirectBus(hub, "ctrl"), codec), step,  # type: ignore[arg-type]
                       period=period)
    host = Transmitter(DirectBus(hub, "host"), codec)
    hub.handlers = {"rig": rig.on_message, "ctrl": loop.on_message_lockstep,
                    "host": lambda m: None}
    for k in range(len(profile)):
        hub.t = k * period
        x = float(profile.x[k])
        host.send("HOST_MotionReq", {
            "MotReq_Mode": 0 if math.isnan(x) else 1, "MotReq_Enable": 1, "MotReq_ResetHold": 0,
            "MotReq_Velocity": float(profile.v[k]), "MotReq_Position": 0.0 if math.isnan(x) else x,
        })
        host.send("HOST_RigForceReq", {"RigForce_Enable": 1,
                                       "RigForce_Force": float(profile.force[k])})
        host.send("HOST_Sync", {"Sync_Counter": k})
        hub.pump()
    return hub.log


def wall_clock() -> float:  # pragma: no cover - a hook for profiling
    return time.perf_counter()
