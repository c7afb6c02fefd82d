"""Host, controller and rig over a bus in lockstep: the same frames as with direct calls.

On the host these run on python-can's ``virtual`` bus (one process, three threads:
nothing real can carry frames between processes on a kernel without CAN). The
separate-process variant over a real SocketCAN vcan0 is marked ``vcan`` and runs in
the vcan VM (scripts/test-vcan), with the daemon's live view on; the same run checks the
live stream against the status frames.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import can
import numpy as np
import pytest

from eha_ctrl.cli import make_step
from eha_ctrl.loop import BusIO, ControlLoop
from hil.harness.bus_runner import BusRunner, HostProfile
from hil.harness.direct import run_direct
from hil.harness.processes import rig_and_daemon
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


@pytest.fixture(scope="module")
def over_vcan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Rig and daemon as processes over vcan0 in lockstep, the daemon with ``--live`` (the
    stream written to an MCAP file too): the bus recording and the MCAP file."""
    tmp = tmp_path_factory.mktemp("vcan")
    mcap = tmp / "live.mcap"
    rig = ["-m", "hil", "rig", "--interface", "socketcan", "--channel", "vcan0", "--lockstep",
           "--x0", "0.1", "--force0", "-20000", "--max-periods", str(N)]
    ctl = ["-m", "eha_ctrl.cli", "run", "--interface", "socketcan", "--channel", "vcan0",
           "--lockstep", "--max-steps", str(N), "--live", "--live-port", "0",
           "--live-mcap", str(mcap)]
    with rig_and_daemon(rig, ctl):  # both started in parallel, ready after their imports
        bus = can.Bus(interface="socketcan", channel="vcan0", fd=True)
        rec = Recorder(tmp / "run.blf")
        try:
            BusRunner(bus, listeners=[rec], answer_timeout=120.0).run(profile())
        finally:
            rec.stop()
            bus.shutdown()
    return tmp / "run.blf", mcap


@pytest.mark.vcan
@pytest.mark.skipif(not _vcan_available(), reason="no vcan0 here: run scripts/test-vcan")
def test_separate_processes_over_vcan_bit_identical(direct_frames: list[tuple[int, bytes]],
                                                     over_vcan: tuple[Path, Path]) -> None:
    """With the live view on, too: the stream is off the loop's path."""
    got = frames_of(read_log(over_vcan[0]))
    assert got == direct_frames


@pytest.mark.vcan
@pytest.mark.skipif(not _vcan_available(), reason="no vcan0 here: run scripts/test-vcan")
def test_live_stream_over_vcan_matches_the_status_frames(over_vcan: tuple[Path, Path]) -> None:
    """``eha-ctrl run --live`` against the simulated rig on vcan0: every step of the
    stream (here its MCAP copy) carries what that step's CTRL_Status frame says."""
    pytest.importorskip("foxglove")
    from mcap.reader import make_reader

    from eha_ctrl.io.codec import Codec

    blf, mcap = over_vcan
    codec = Codec()
    sid = codec.message("CTRL_Status").frame_id
    status = [codec.decode(sid, m.data)[1] for m in read_log(blf) if m.arbitration_id == sid]
    with open(mcap, "rb") as f:
        samples = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert len(samples) == len(status) == N
    res = codec.message("CTRL_Status").get_signal_by_name("CtrlSt_VelocityCmd").scale
    for k, (s, f) in enumerate(zip(samples, status, strict=True)):
        assert s["step"] == k
        assert (s["quadrant"], s["hold"], s["phase"], s["overruns"]) == (
            f["CtrlSt_Quadrant"], f["CtrlSt_Hold"], f["CtrlSt_SyncPhase"], f["CtrlSt_Overruns"])
        assert abs(s["v_loop"] - f["CtrlSt_VelocityCmd"]) <= res
    assert 1 in {s["quadrant"] for s in samples}
