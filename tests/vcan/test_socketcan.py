"""The I/O edge over a real SocketCAN bus (vcan0, CAN FD MTU) and can-utils."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import time

import can
import pytest
from roundtrip_cases import message_values, round_trip_all
from vcan_env import CHANNEL, REPLAY_CHANNEL, have_iface

from eha_ctrl.io.bus import open_bus
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter

pytestmark = pytest.mark.vcan
TIMEOUT = 20.0  # s, generous: the VM is emulated and slow


@pytest.fixture
def pair():
    a = open_bus("socketcan", CHANNEL, fd=True)
    b = open_bus("socketcan", CHANNEL, fd=True)
    yield a, b
    a.shutdown()
    b.shutdown()


def receive_until(bus, rx, done, t0=0.0):
    """Feed frames into ``rx`` until ``done()``; t_rx is a frame count, not a clock."""
    n = t0
    while not done():
        msg = bus.recv(TIMEOUT)
        assert msg is not None, f"timed out; accepted {dict(rx.accepted)}, drops {dict(rx.drops)}"
        n += 1.0
        rx.on_frame(msg, t_rx=n)
    return n


def test_every_message_round_trips(pair):
    round_trip_all(*pair, timeout=TIMEOUT)


def test_periodic_via_broadcast_manager(pair, codec):
    a, b = pair
    tx = Transmitter(a, codec)
    rx = Receiver(codec)
    values = message_values(codec, "CTRL_InverterCmd")
    pf = tx.start_periodic("CTRL_InverterCmd", values, period=0.005)
    try:
        assert pf.is_periodic
        receive_until(b, rx, lambda: rx.drops["repeat"] >= 2)
        pf.update({**values, "InvCmd_Enable": 0})
        n = receive_until(b, rx, lambda: rx.accepted["CTRL_InverterCmd"] >= 2)
    finally:
        tx.stop_all()
    assert rx.store.get("InvCmd_Enable", n, 1.0) == 0
    assert rx.drops["crc"] == rx.drops["jump"] == 0


def cansend(frame_id: int, data: bytes, flags: int = 1) -> None:
    """Send one CAN FD frame with can-utils (flags 1 = bit-rate switch)."""
    subprocess.run(
        ["cansend", CHANNEL, f"{frame_id:03X}##{flags:X}{data.hex().upper()}"],
        check=True,
        timeout=TIMEOUT,
    )


def test_cansend_bad_crc_and_repeated_counter_are_rejected(can_utils, codec):
    bus = open_bus("socketcan", CHANNEL, fd=True)
    try:
        tx = Transmitter(None, codec)
        values = message_values(codec, "CTRL_ValveCmd")
        good = bytes(tx.frame("CTRL_ValveCmd", values).data)
        nxt = bytes(tx.frame("CTRL_ValveCmd", values).data)  # next counter
        bad = bytearray(nxt)
        bad[0] ^= 0x5A  # the same frame with a wrong CRC
        rx = Receiver(codec)
        for data in (good, good, bytes(bad), nxt):
            cansend(0x110, data)
            msg = bus.recv(TIMEOUT)
            assert msg is not None and msg.is_fd and msg.arbitration_id == 0x110
            rx.on_frame(msg, 1.0)
    finally:
        bus.shutdown()
    assert rx.accepted["CTRL_ValveCmd"] == 2  # good, nxt (the bad CRC left the reference)
    assert rx.drops["repeat"] == 1
    assert rx.drops["crc"] == 1


def start_candump(*args: str) -> subprocess.Popen:
    p = subprocess.Popen(["candump", *args], stdout=subprocess.PIPE, bufsize=0)
    time.sleep(1.0)  # let candump bind before frames are sent (not an assertion on time)
    return p


def read_lines(p: subprocess.Popen, n: int) -> list[str]:
    """Read ``n`` lines of candump output (unbuffered), then stop candump."""
    assert p.stdout is not None
    fd = p.stdout.fileno()
    buf = b""
    try:
        while buf.count(b"\n") < n:
            ready, _, _ = select.select([fd], [], [], TIMEOUT)
            assert ready, f"candump printed only {buf!r}"
            chunk = os.read(fd, 65536)
            assert chunk, f"candump ended after {buf!r}"
            buf += chunk
    finally:
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=TIMEOUT)
    return [line + "\n" for line in buf.decode().splitlines()]


LOG_FD = re.compile(
    r"\((?P<t>[0-9.]+)\) (?P<ch>\S+) (?P<id>[0-9A-F]+)##(?P<flags>[0-9A-F])(?P<data>[0-9A-F]*)"
)


def test_candump_shows_the_frames(can_utils, pair, codec):
    a, _ = pair
    dump = start_candump("-L", CHANNEL)
    tx = Transmitter(a, codec)
    sent = [tx.send(n, message_values(codec, n)) for n in ("CTRL_InverterCmd", "SENS_Pressures",
                                                           "HOST_Sync")]
    lines = read_lines(dump, len(sent))
    for m, line in zip(sent, lines, strict=True):
        # candump log format for CAN FD: (time) channel <id>##<flags><data>
        got = LOG_FD.match(line)
        assert got is not None, line
        assert int(got["id"], 16) == m.arbitration_id
        assert int(got["flags"], 16) & 0x1  # bit-rate switch
        assert bytes.fromhex(got["data"]) == bytes(m.data)


@pytest.mark.skipif(
    not (have_iface(CHANNEL) and have_iface(REPLAY_CHANNEL)),
    reason=f"needs {CHANNEL} and {REPLAY_CHANNEL} (replay target); run scripts/test-vcan",
)
def test_canplayer_replays_a_recorded_log(can_utils, pair, codec, tmp_path):
    a, _ = pair
    log = tmp_path / "rec.log"
    dump = start_candump("-L", CHANNEL)
    tx = Transmitter(a, codec)
    n_frames = 20
    for i in range(n_frames):
        name = ("SENS_Pressures", "SENS_Motion")[i % 2]
        tx.send(name, message_values(codec, name, k=i))
    log.write_text("".join(read_lines(dump, n_frames)))
    assert len(log.read_text().splitlines()) == n_frames
    listener = open_bus("socketcan", REPLAY_CHANNEL, fd=True)
    try:
        subprocess.run(
            ["canplayer", "-I", str(log), f"{REPLAY_CHANNEL}={CHANNEL}"], check=True, timeout=60
        )
        rx = Receiver(codec)
        receive_until(listener, rx, lambda: sum(rx.accepted.values()) >= n_frames)
    finally:
        listener.shutdown()
    # the replay is the same E2E-valid sequence: nothing dropped
    assert rx.accepted == {"SENS_Pressures": n_frames // 2, "SENS_Motion": n_frames // 2}
    assert not rx.drops
    # and python-can reads the same log
    frames = list(can.LogReader(str(log)))
    assert len(frames) == n_frames and all(f.is_fd for f in frames)


def test_open_bus_refuses_fd_on_a_classic_mtu_interface():
    import subprocess as sp

    from eha_ctrl.io.bus import BusError

    sp.run(["ip", "link", "add", "dev", "vcanc", "type", "vcan"], check=True)
    try:
        sp.run(["ip", "link", "set", "vcanc", "mtu", "16"], check=True)  # classic CAN MTU
        sp.run(["ip", "link", "set", "up", "vcanc"], check=True)
        with pytest.raises(BusError, match="MTU 72"):
            open_bus("socketcan", "vcanc", fd=True)
        open_bus("socketcan", "vcanc", fd=False).shutdown()
    finally:
        sp.run(["ip", "link", "del", "vcanc"], check=False)
