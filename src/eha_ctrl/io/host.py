"""The host's motion request (``HOST_MotionReq``): the one encoding of its signals.

:func:`motion_request_signals` is the inverse of :meth:`eha_ctrl.loop.BusIO.request`: a
:class:`~eha_ctrl.types.Request` (velocity [m/s], position [m] or NaN for velocity mode,
the reset request) becomes the frame's signals; :class:`HostSender` sends it through a
:class:`~eha_ctrl.io.tx.Transmitter` (alive counter and CRC of the E2E protection).

>>> motion_request_signals(Request(v=0.05))  # doctest: +NORMALIZE_WHITESPACE
{'MotReq_Mode': 0, 'MotReq_Enable': 1, 'MotReq_ResetHold': 0, 'MotReq_Velocity': 0.05,
 'MotReq_Position': 0.0}
>>> motion_request_signals(Request(v=0.0, x_ref=0.2, reset=True))["MotReq_Mode"]
1
"""

from __future__ import annotations

import math

import can

from eha_ctrl.io.guard import MOTION_REQ
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Request

__all__ = ["MOTION_REQ", "HostSender", "motion_request_signals"]


def motion_request_signals(request: Request, *, enable: bool = True) -> dict[str, float | int]:
    """The signals of ``HOST_MotionReq`` for ``request``: position mode when ``x_ref`` is
    a number, velocity mode (position 0) when it is NaN; ``enable`` the drive enable."""
    pos = not math.isnan(request.x_ref)
    return {"MotReq_Mode": int(pos), "MotReq_Enable": int(enable),
            "MotReq_ResetHold": int(request.reset), "MotReq_Velocity": float(request.v),
            "MotReq_Position": float(request.x_ref) if pos else 0.0}


class HostSender:
    """Sends the host's motion requests through a transmitter (its E2E counter)."""

    def __init__(self, tx: Transmitter) -> None:
        self.tx = tx

    def frame(self, request: Request) -> can.Message:
        """The next ``HOST_MotionReq`` frame for ``request`` (not sent)."""
        return self.tx.frame(MOTION_REQ, motion_request_signals(request))

    def send(self, request: Request) -> can.Message:
        """Send ``HOST_MotionReq`` for ``request`` now; returns the frame."""
        return self.tx.send(MOTION_REQ, motion_request_signals(request))
