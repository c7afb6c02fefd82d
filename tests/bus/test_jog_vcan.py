"""``eha-ctrl jog`` over a real vcan0: the rig and the daemon as processes in lockstep, a
host that only sends the periods' SYNC and force set-point, and the jog process sending
the motion requests (reset, then +50 mm/s): the rod extends.

Marked ``vcan``: runs in the vcan VM (scripts/test-vcan), skipped elsewhere.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import can
import pytest

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from hil.harness.processes import DAEMON_READY, RIG_READY, await_ready, spawn

MAX_PERIODS = 20000  # a bound only: the run ends with the jog


class _Host:
    """SYNC and force each period; waits for the period's rod position and status."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.tx = Transmitter(bus)
        self.codec = Codec()
        self.mid = self.codec.message("SENS_Motion").frame_id
        self.sid = self.codec.message("CTRL_Status").frame_id
        self.k = 0
        self.x = float("nan")
        self.hold = 1

    def period(self) -> None:
        self.tx.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -20e3})
        self.tx.send("HOST_Sync", {"Sync_Counter": self.k % 2**32})
        self.k += 1
        want = {self.mid, self.sid}
        while want:
            m = self.bus.recv(timeout=60.0)
            assert m is not None, f"period {self.k}: expected the rig's and the daemon's answer"
            if m.arbitration_id in want:
                want.discard(m.arbitration_id)
                sig = self.codec.decode(m.arbitration_id, m.data)[1]
                if m.arbitration_id == self.mid:
                    self.x = float(sig["Motion_RodPosition"])
                else:
                    self.hold = int(sig["CtrlSt_Hold"])


@pytest.mark.vcan
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 here: run scripts/test-vcan")
def test_jog_extends_the_rod_over_vcan() -> None:
    rig = spawn(["-m", "hil", "rig", "--interface", "socketcan", "--channel", "vcan0",
                 "--lockstep", "--x0", "0.1", "--force0", "-20000"])
    ctl = spawn(["-m", "eha_ctrl.cli", "run", "--interface", "socketcan", "--channel",
                 "vcan0", "--lockstep"])
    jog: subprocess.Popen[str] | None = None
    try:
        await_ready(rig, RIG_READY, "rig process")
        await_ready(ctl, DAEMON_READY, "controller daemon")
        bus = can.Bus(interface="socketcan", channel="vcan0", fd=True)
        try:
            host = _Host(bus)
            host.period()
            t0 = time.monotonic()
            for _ in range(20):
                host.period()
            x0 = host.x
            # the jog lasts about 300 periods, however fast the (emulated) machine runs them
            per_period = (time.monotonic() - t0) / 20  # [s] of wall time
            duration = min(120.0, max(1.5, 300 * per_period))
            # the daemon sees the latest request at each step: the reset must outlast a
            # few periods (at 10 ms a frame), however slow the machine
            reset_frames = min(1000, max(5, int(5 * per_period / 0.01) + 1))
            jog = subprocess.Popen([sys.executable, "-m", "eha_ctrl.cli", "jog", "--interface",
                                    "socketcan", "--channel", "vcan0", "--reset",
                                    "--reset-frames", str(reset_frames),
                                    "--velocity", "0.05", "--for", f"{duration:.2f}"], text=True)
            moved = False
            while jog.poll() is None and host.k < MAX_PERIODS:
                host.period()
                moved = moved or host.hold == 0
            for _ in range(20):
                host.period()
        finally:
            bus.shutdown()
        assert jog.wait(timeout=60) == 0
        assert moved, "the reset took the daemon out of HOLD"
        assert host.x - x0 > 1e-3, (x0, host.x, host.k, duration)  # extended
    finally:
        for p in (jog, ctl, rig):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in (jog, ctl, rig):
            if p is not None:
                try:
                    p.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    p.kill()
