"""Round trips over python-can's in-process ``virtual`` bus."""

from __future__ import annotations

import can
import pytest
from roundtrip_cases import message_values, round_trip_all

from eha_ctrl.io.bus import BusError, open_bus
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter


@pytest.fixture
def pair(request):
    ch = f"eha-test-{request.node.name}"
    a = open_bus("virtual", ch, fd=True)
    b = open_bus("virtual", ch, fd=True)
    yield a, b
    a.shutdown()
    b.shutdown()


def test_every_message_round_trips(pair):
    round_trip_all(*pair)


def test_frames_are_fd_with_brs(pair, codec):
    a, b = pair
    Transmitter(a, codec).send("SENS_Pressures", message_values(codec, "SENS_Pressures"))
    msg = b.recv(5.0)
    assert msg is not None and msg.is_fd and msg.bitrate_switch and len(msg.data) == 12


def test_periodic_task_repeats_are_dropped_updates_accepted(pair, codec):
    a, b = pair
    tx = Transmitter(a, codec)
    rx = Receiver(codec)
    values = message_values(codec, "CTRL_ValveCmd")
    pf = tx.start_periodic("CTRL_ValveCmd", values, period=0.002)
    assert pf.is_periodic
    n = 0
    try:
        while rx.drops["repeat"] < 2:  # unchanged re-sends carry the same counter
            msg = b.recv(5.0)
            assert msg is not None
            n += 1
            rx.on_frame(msg, t_rx=float(n))
        pf.update({**values, "ValveCmd_LhPist": 0.5})
        while rx.accepted["CTRL_ValveCmd"] < 2:
            msg = b.recv(5.0)
            assert msg is not None
            n += 1
            rx.on_frame(msg, t_rx=float(n))
    finally:
        tx.stop_all()
    assert rx.store.get("ValveCmd_LhPist", float(n), 1.0) == pytest.approx(0.5)
    assert rx.drops["crc"] == 0 and rx.drops["jump"] == 0


class NoPeriodicBus:
    """A bus with plain sends only."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


def test_plain_sends_without_periodic_support(codec):
    bus = NoPeriodicBus()
    tx = Transmitter(bus, codec)
    values = message_values(codec, "CTRL_InverterCmd")
    pf = tx.start_periodic("CTRL_InverterCmd", values)
    assert not pf.is_periodic and len(bus.sent) == 1
    pf.update(values)
    assert len(bus.sent) == 2
    rx = Receiver(codec)
    assert [rx.on_frame(m, 1.0) for m in bus.sent] == ["CTRL_InverterCmd"] * 2


def test_out_of_range_signal_is_absent_not_stored(codec):
    # a sensor node reporting 655.35 bar (raw 0xFFFF) marks a failed channel
    tx_bus = NoPeriodicBus()
    tx = Transmitter(tx_bus, codec)
    values = message_values(codec, "SENS_Pressures")
    msg = tx.frame("SENS_Pressures", values)
    raw = bytearray(msg.data)
    raw[2:4] = b"\xff\xff"  # Press_Pist
    msg.data = bytearray(tx.e2e.seal(0x220, raw, 0))
    rx = Receiver(codec)
    assert rx.on_frame(msg, 1.0) == "SENS_Pressures"
    assert rx.store.get("Press_Pist", 1.0, 1.0) is None
    assert rx.store.get("Press_Rod", 1.0, 1.0) is not None
    assert rx.drops["range"] == 1


def test_unknown_ids_and_error_frames_are_counted(codec):
    rx = Receiver(codec)
    assert rx.on_frame(can.Message(arbitration_id=0x7FF, data=b"", is_fd=True), 0.0) is None
    assert rx.on_frame(can.Message(is_error_frame=True), 0.0) is None
    assert rx.drops == {"unknown_id": 1, "error_frame": 1}


def test_open_bus_errors_are_clear():
    with pytest.raises(BusError, match="expected one of"):
        open_bus("no-such-interface", "x")


def test_open_bus_names_a_missing_socketcan_interface():
    with pytest.raises(BusError, match="no-such-can9|socketcan"):
        open_bus("socketcan", "no-such-can9")


def test_drain_reads_what_is_waiting_and_stamps_with_the_given_clock(pair, codec):
    a, b = pair
    tx = Transmitter(a, codec)
    for name in ("SENS_Pressures", "SENS_Motion", "INV_Status"):
        tx.send(name, message_values(codec, name))
    stamps = iter([10.0, 10.1, 10.2])
    rx = Receiver(codec)
    assert rx.drain(b, lambda: next(stamps), max_frames=2) == 2
    assert rx.store.age("Motion_Force", 10.5) == pytest.approx(0.4)
    assert rx.store.age("InvSt_Speed", 10.5) is None  # third frame still waiting
    assert rx.drain(b, lambda: next(stamps)) == 1
    assert rx.dropped() == {"crc": 0, "repeat": 0, "jump": 0, "length": 0}
