"""Host, controller and rig over a bus in lockstep: the same frames as with direct calls.

On the host these run on python-can's ``virtual`` bus (one process, three threads:
nothing real can carry frames between processes on a kernel without CAN). The
separate-process variant over a real SocketCAN vcan0 is marked ``vcan`` and runs in
the vcan VM (scripts/test-vcan).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import can
import numpy as np
import pytest

from eha_ctrl.cli import make_step
from eha_ctrl.loop import BusIO, ControlLoop
from hil.harness.bus_runner import BusRunner, HostProfile
from hil.harness.direct import run_direct
from hil.harness.rig_process import RigProcess
from hil.plant import Plant
from recordings.recorder import Recorder, read_log

IDS = {0x100, 0x110, 0x200, 0x210, 0x220, 0x230, 0x300}


N = 400  # periods: small, the vcan variant runs in an emulated guest


def profile(n: int = N) -> HostProfile:
    t = np.arange(n) * 1e-3
    v = np.where((t > 0.05) & (t < 0.3), 0.08, 0.0)
    return HostProfile(v=v, x=np.full(n, np.nan), force=np.full(n, -20e3))


def frames_of(msgs: list[can.Message]) -> list[tuple[int, bytes]]:
    """Every stream's frames in order, streams one after the other (the order *between*
    senders on a real bus depends on scheduling; each sender's own order does not)."""
    return [(i, bytes(m.data)) for i in sorted(IDS) for m in msgs if m.arbitration_id == i]


@pytest.fixture(scope="module")
def direct_frames() -> list[tuple[int, bytes]]:
    return frames_of(run_direct(profile(), Plant(x0=0.1, force0=-20e3), make_step()))


def test_direct_run_moves_the_actuator(direct_frames: list[tuple[int, bytes]]) -> None:
    from eha_ctrl.io.codec import Codec

    codec = Codec()
    xs = [codec.decode(i, d)[1]["Motion_RodPosition"] for i, d in direct_frames if i == 0x230]
    assert len(xs) == N
    # 80 mm/s for 0.25 s, less the controller's start-up (pre-pressurise, valve, motor lag)
    assert 0.3 * 0.02 < xs[-1] - xs[0] < 1.05 * 0.02


def test_virtual_bus_threads_bit_identical_to_direct(direct_frames: list[tuple[int, bytes]],
                                                     tmp_path: Path) -> None:
    ch = f"lockstep-{os.getpid()}"
    buses = [can.Bus(interface="virtual", channel=ch, fd=True) for _ in range(3)]
    rig = RigProcess(buses[0], Plant(x0=0.1, force0=-20e3))
    loop = ControlLoop(BusIO(buses[1]), make_step())
    rec = Recorder(tmp_path / "run.blf")
    runner = BusRunner(buses[2], listeners=[rec])
    threads = [threading.Thread(target=rig.run_lockstep, kwargs={"idle_timeout": 5}),
               threading.Thread(target=loop.run_lockstep, kwargs={"idle_timeout": 5})]
    for th in threads:
        th.start()
    try:
        assert runner.run(profile()) == N
    finally:
        rig.stop_event.set()
        loop.stop_event.set()
        for th in threads:
            th.join()
        rec.stop()
        for b in buses:
            b.shutdown()
    got = frames_of(read_log(tmp_path / "run.blf"))
    assert got == direct_frames


def _vcan_available() -> bool:
    return os.path.exists("/sys/class/net/vcan0")


@pytest.mark.vcan
@pytest.mark.skipif(not _vcan_available(), reason="no vcan0 here: run scripts/test-vcan")
def test_separate_processes_over_vcan_bit_identical(direct_frames: list[tuple[int, bytes]],
                                                     tmp_path: Path) -> None:
    env = dict(os.environ)
    rig = subprocess.Popen([sys.executable, "-m", "hil", "rig", "--interface", "socketcan",
                            "--channel", "vcan0", "--lockstep", "--x0", "0.1", "--force0",
                            "-20000", "--max-periods", str(N)], stdout=subprocess.PIPE,
                           text=True, env=env)
    ctl = subprocess.Popen([sys.executable, "-m", "eha_ctrl.cli", "run", "--interface",
                            "socketcan", "--channel", "vcan0", "--lockstep", "--max-steps", str(N)],
                           stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert rig.stdout is not None and ctl.stdout is not None
        assert rig.stdout.readline().strip() == "rig ready"  # after its imports and compile
        assert ctl.stdout.readline().strip() == "controller ready"
        bus = can.Bus(interface="socketcan", channel="vcan0", fd=True)
        rec = Recorder(tmp_path / "run.blf")
        try:
            BusRunner(bus, listeners=[rec], answer_timeout=120.0).run(profile())
        finally:
            rec.stop()
            bus.shutdown()
        assert rig.wait(timeout=60) == 0
        assert ctl.wait(timeout=60) == 0
    finally:
        for p in (rig, ctl):
            if p.poll() is None:
                p.kill()
    got = frames_of(read_log(tmp_path / "run.blf"))
    assert got == direct_frames
