"""The live view over a real vcan0: rig and daemon as processes in lockstep, the daemon
with ``--live``; its MCAP stream matches the status frames it sent on the bus.

Marked ``vcan``: runs in the vcan VM (scripts/test-vcan), skipped elsewhere.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from eha_ctrl.io.codec import Codec
from hil.harness.bus_runner import BusRunner, HostProfile
from hil.harness.processes import rig_and_daemon
from recordings.recorder import Recorder, read_log

N = 300  # periods: short, the guest is emulated


def _profile() -> HostProfile:
    t = np.arange(N) * 1e-3
    v = np.where((t > 0.03) & (t < 0.2), 0.06, 0.0)
    return HostProfile(v=v, x=np.full(N, np.nan), force=np.full(N, -20e3))


@pytest.mark.vcan
@pytest.mark.skipif(os.environ.get("EHA_VCAN_LONG") != "1",
                    reason="several minutes under emulation: EHA_VCAN_LONG=1 runs it")
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 here: run scripts/test-vcan")
def test_live_mcap_over_vcan_matches_status_frames(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    from mcap.reader import make_reader

    mcap = tmp_path / "live.mcap"
    rig = ["-m", "hil", "rig", "--interface", "socketcan", "--channel", "vcan0", "--lockstep",
           "--x0", "0.1", "--force0", "-20000", "--max-periods", str(N)]
    ctl = ["-m", "eha_ctrl.cli", "run", "--interface", "socketcan", "--channel", "vcan0",
           "--lockstep", "--max-steps", str(N), "--live", "--live-port", "0",
           "--live-mcap", str(mcap)]
    with rig_and_daemon(rig, ctl):
        bus = can.Bus(interface="socketcan", channel="vcan0", fd=True)
        rec = Recorder(tmp_path / "run.blf")
        try:
            BusRunner(bus, listeners=[rec], answer_timeout=120.0).run(_profile())
        finally:
            rec.stop()
            bus.shutdown()
    codec = Codec()
    sid = codec.message("CTRL_Status").frame_id
    status = [codec.decode(sid, m.data)[1] for m in read_log(tmp_path / "run.blf")
              if m.arbitration_id == sid]
    with open(mcap, "rb") as f:
        samples = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert len(samples) == len(status) == N, sys.version
    res = codec.message("CTRL_Status").get_signal_by_name("CtrlSt_VelocityCmd").scale
    for k, (s, f) in enumerate(zip(samples, status, strict=True)):
        assert s["step"] == k
        assert (s["quadrant"], s["hold"], s["phase"], s["overruns"]) == (
            f["CtrlSt_Quadrant"], f["CtrlSt_Hold"], f["CtrlSt_SyncPhase"], f["CtrlSt_Overruns"])
        assert abs(s["v_loop"] - f["CtrlSt_VelocityCmd"]) <= res
    assert 1 in {s["quadrant"] for s in samples}
