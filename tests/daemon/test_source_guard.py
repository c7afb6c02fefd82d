"""With ``source_guard = true`` the daemon's I/O edge runs the source guard: a second
sender of the host's request trips it and the request becomes absent (the supervisor's
STALE_REQUEST -> HOLD); one sender's request is used; on a bus that echoes the daemon's
own frames they are no impersonation."""

from __future__ import annotations

import math

import can

from eha_ctrl.cli import DaemonConfig, make_io, make_step
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import HostSender
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import ControlLoop
from eha_ctrl.paramfile import load
from eha_ctrl.types import Request

REQ = Request(v=0.05)


class _Sink:
    """A bus that keeps what the daemon sends (no frames come back from it)."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


def _daemon(**cfg: object) -> tuple[ControlLoop, _Sink]:
    bus = _Sink()
    conf = load(DaemonConfig, {"lockstep": True, "source_guard": True, **cfg}, source="<test>")
    io = make_io(bus, conf)
    return ControlLoop(io, make_step()), bus  # type: ignore[arg-type]


def test_one_sender_is_used_a_second_one_makes_the_request_absent():
    loop, _ = _daemon()
    host = HostSender(Transmitter(_Sink()))
    spoofer = HostSender(Transmitter(_Sink()))
    for k in range(5):
        loop.io.feed(host.frame(REQ), k * 1e-3)
        loop._do_step(k * 1e-3, k * 1e-3)
    r = loop.io.request(5e-3)
    assert r.v == 0.05 and math.isfinite(r.age)
    for k in range(5, 10):  # a second node sends well-formed requests of its own
        loop.io.feed(host.frame(REQ), k * 1e-3)
        loop.io.feed(spoofer.frame(Request(v=-0.2)), k * 1e-3)
        loop._do_step(k * 1e-3, k * 1e-3)
    r = loop.io.request(10e-3)
    assert r.v != -0.2 and math.isinf(r.age)
    assert loop.io.rx.guard.tripped  # the supervisor answers the absent request with HOLD


def test_own_frames_echoed_by_udp_multicast_are_not_impersonation():
    loop, bus = _daemon(interface="udp_multicast", channel="239.74.163.2")
    host = HostSender(Transmitter(_Sink()))
    for k in range(30):
        loop.io.feed(host.frame(REQ), k * 1e-3)
        loop._do_step(k * 1e-3, k * 1e-3)
        for m in bus.sent:  # the bus hands the daemon its own frames back
            loop.io.feed(m, k * 1e-3)
        bus.sent.clear()
    assert loop.io.rx.drops["own_echo"] > 0
    assert loop.io.rx.drops["impersonation"] == 0 and not loop.io.rx.guard.tripped


def test_a_foreign_controller_frame_is_impersonation():
    loop, _ = _daemon()
    other = Transmitter(_Sink(), Codec())
    loop.io.feed(other.frame("CTRL_ValveCmd", {"ValveCmd_LhPist": 1.5, "ValveCmd_LhRod": 1.5,
                                               "ValveCmd_DiffPist": 0, "ValveCmd_DiffRod": 0}),
                 0.0)
    assert loop.io.rx.drops["impersonation"] == 1


def test_the_guard_is_off_unless_configured():
    bus = _Sink()
    io = make_io(bus, load(DaemonConfig, {"lockstep": True}, source="<test>"))
    assert io.rx.guard is None  # type: ignore[attr-defined]
