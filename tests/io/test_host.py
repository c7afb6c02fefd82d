"""The host's motion request: encoded from a Request, decoded by the daemon's I/O edge
(eha_ctrl.loop.BusIO.request) into the same Request, quantised to the DBC's resolution."""

from __future__ import annotations

import math

import can
import pytest

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import MOTION_REQ, HostSender, motion_request_signals
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import BusIO
from eha_ctrl.types import Request


class _Sink:
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        return None


@pytest.mark.parametrize("request_", [
    Request(v=0.05), Request(v=-0.12, reset=True), Request(v=0.0, x_ref=0.2),
    Request(v=0.03, x_ref=0.31, reset=True),
])
def test_the_daemon_decodes_what_the_host_encodes(request_: Request) -> None:
    codec = Codec()
    io = BusIO(_Sink(), codec)  # type: ignore[arg-type]
    frame = HostSender(Transmitter(_Sink(), codec)).frame(request_)
    assert codec.message(MOTION_REQ).frame_id == frame.arbitration_id
    io.feed(frame, 0.0)
    got = io.request(0.0)
    res = {s: codec.signals[s].resolution for s in ("MotReq_Velocity", "MotReq_Position")}
    assert got.v == pytest.approx(request_.v, abs=res["MotReq_Velocity"])
    assert got.reset == request_.reset
    if math.isnan(request_.x_ref):
        assert math.isnan(got.x_ref)
    else:
        assert got.x_ref == pytest.approx(request_.x_ref, abs=res["MotReq_Position"])


def test_a_disabled_request_is_velocity_zero_to_the_daemon() -> None:
    codec = Codec()
    io = BusIO(_Sink(), codec)  # type: ignore[arg-type]
    tx = Transmitter(_Sink(), codec)
    io.feed(tx.frame(MOTION_REQ, motion_request_signals(Request(v=0.1), enable=False)), 0.0)
    assert io.request(0.0).v == 0.0


def test_counters_advance_per_frame_as_with_the_transmitter() -> None:
    a, b = Transmitter(_Sink()), HostSender(Transmitter(_Sink()))
    for v in (0.01, 0.02, 0.02, -0.05):
        r = Request(v=v)
        assert bytes(b.send(r).data) == bytes(a.send(MOTION_REQ, motion_request_signals(r)).data)
