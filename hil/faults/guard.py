"""Controller-side guard against a second sender on the bus (a wrapper of ``BusIO``).

Two kinds of evidence, both decided per control period:

- a frame with an ID the controller itself transmits (``CTRL_*``) arrives from the bus:
  another node impersonates the controller;
- the host's ``HOST_MotionReq`` arrives more than once with a valid CRC in one period, or
  with a bad CRC, a repeated or a jumping counter (interleaved sequences of two sources).

The request frame of a period is held back and used only if it was the period's single,
valid frame. Anomalies within a sliding window (:class:`~firmware_model.faults.GuardParams`)
trip the guard: the request stream is then made *absent* (age infinite), which the
supervisor answers with HOLD, and a log line says why. The trip clears after a clean
window; leaving HOLD then still needs the host's reset, as for every other cause.

This belongs in :class:`eha_ctrl.io.rx.Receiver` and the supervisor (a fault bit of its
own); it is a wrapper here so that the base classes stay as they are.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import Verdict
from eha_ctrl.loop import BusIO
from eha_ctrl.types import Request
from firmware_model.faults import GuardParams, SourceGuard

log = logging.getLogger("hil.faults.guard")

MOTION_REQ = "HOST_MotionReq"
OWN_IDS = ("CTRL_InverterCmd", "CTRL_ValveCmd", "CTRL_Status")


class GuardedBusIO(BusIO):
    """:class:`BusIO` with the source guard of the module doc; call :meth:`end_period`
    once per period before reading the inputs."""

    def __init__(self, bus: can.BusABC, codec: Codec | None = None,
                 guard: GuardParams | None = None, **kw: object) -> None:
        super().__init__(bus, codec, **kw)  # type: ignore[arg-type,unused-ignore]
        self.guard = SourceGuard((MOTION_REQ,), guard)
        self._own = {self.codec.message(n).frame_id for n in OWN_IDS}
        self._req_id = self.codec.message(MOTION_REQ).frame_id
        self._held: tuple[can.Message, float] | None = None
        self.impersonations = 0
        self._was_tripped = False
        self.applied: list[can.Message] = []  # request frames whose values were used

    def feed(self, msg: can.Message, now: float) -> str | None:
        fid = msg.arbitration_id
        if fid in self._own and not msg.is_error_frame:
            self.impersonations += 1
            self.guard.rejected["impersonation"] += 1
            self.guard._anomaly()
            return None
        if fid != self._req_id or msg.is_error_frame or msg.is_remote_frame:
            return super().feed(msg, now)
        verdict = self.rx.e2e.accept(fid, msg.data)
        self.guard.saw(MOTION_REQ, verdict)
        if verdict != Verdict.OK:
            self.rx.drops[verdict.value] += 1
            return None
        self._held = (msg, now)
        return MOTION_REQ

    def end_period(self) -> None:
        """Apply this period's request frame if the guard allows it; log trips."""
        use = self.guard.end_period()
        if MOTION_REQ in use and self._held is not None:
            msg, t = self._held
            _, values = self.codec.decode(msg.arbitration_id, msg.data)
            bad = [k for k, v in values.items() if not self.codec.in_range(k, v)]
            self.rx.store.invalidate(bad)
            self.rx.store.put({k: v for k, v in values.items() if k not in bad}, t)
            self.rx.accepted[MOTION_REQ] += 1
            self.applied.append(msg)
        self._held = None
        if self.guard.tripped != self._was_tripped:
            log.warning("%s", self.guard.log[-1] if self.guard.log else "guard changed")
            self._was_tripped = self.guard.tripped

    def request(self, now: float) -> Request:
        r = super().request(now)
        if self.guard.tripped:
            return replace(r, v=0.0, x_ref=math.nan, reset=False, age=math.inf)
        return r
