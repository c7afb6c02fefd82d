"""The controller's I/O with the source guard switched on (``eha_ctrl.io.guard``).

Two kinds of evidence, both decided per control period:

- a frame with an ID the controller itself transmits (``CTRL_*``) arrives from the bus:
  another node impersonates the controller;
- the host's ``HOST_MotionReq`` arrives more than once with a valid CRC in one period, or
  with a bad CRC, a repeated or a jumping counter (interleaved sequences of two sources).

The request frame of a period is held back and used only if it was the period's single,
valid frame. Anomalies within a sliding window (:class:`~eha_ctrl.io.guard.GuardParams`)
trip the guard: the request stream is then made *absent*, which the supervisor answers
with HOLD, and a log line says why. The trip clears after a clean window; leaving HOLD
then still needs the host's reset, as for every other cause.
"""

from __future__ import annotations

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.guard import GuardParams, RequestGuard, SourceGuard
from eha_ctrl.loop import BusIO


class GuardedBusIO(BusIO):
    """:class:`BusIO` whose receiver has a :class:`RequestGuard`; call :meth:`end_period`
    once per period before reading the inputs. ``applied``: the request frames used."""

    def __init__(self, bus: can.BusABC, codec: Codec | None = None,
                 guard: GuardParams | None = None, **kw: object) -> None:
        super().__init__(bus, codec, **kw)  # type: ignore[arg-type,unused-ignore]
        self.applied: list[can.Message] = []
        self.request_guard = RequestGuard(self.codec, guard, audit=self.applied)
        self.rx.guard = self.request_guard

    @property
    def guard(self) -> SourceGuard:
        return self.request_guard.guard

    @property
    def impersonations(self) -> int:
        return self.request_guard.impersonations

    def end_period(self) -> None:
        """Apply this period's request frame if the guard allows it; log trips."""
        self.rx.end_period()
