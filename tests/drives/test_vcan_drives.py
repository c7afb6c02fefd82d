"""Rig and daemon as separate processes over a real SocketCAN vcan0, with the CiA 402
inverter and the mapped valve driver: the same frames as the direct-call lockstep run.

Runs in the vcan VM: ``scripts/test-vcan tests/drives/test_vcan_drives.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness as H  # noqa: E402

from eha_ctrl.drives.mapped import example_mapping  # noqa: E402
from eha_ctrl.io.codec import Codec  # noqa: E402
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals  # noqa: E402
from eha_ctrl.io.tx import Transmitter  # noqa: E402
from eha_ctrl.types import Request  # noqa: E402

N = 200
IDS = {0x205, 0x185, 0x285, 0x0CEF8027, 0x0CFF2080, 0x220, 0x230, 0x300}
pytestmark = [pytest.mark.vcan,
              pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                                 reason="no vcan0 here: run scripts/test-vcan")]


def v_of(t: float) -> float:
    return 0.03 if t > 0.05 else 0.0


def test_processes_over_vcan_give_the_direct_frames(tmp_path: Path) -> None:
    _, parts = H.run_profile(v_of, lambda t: -20e3, N, x0=0.1, inverter="cia402",
                             valves=H.MAPPED)
    ref = [(m.arbitration_id, bytes(m.data)) for m in parts.frames if m.arbitration_id in IDS]
    mapping = str(example_mapping())
    bus = can.Bus(interface="socketcan", channel="vcan0", fd=True)
    # the daemon first: it waits for the drive's boot-up (the emulated guest is slow)
    cfg = tmp_path / "daemon.toml"
    cfg.write_text("startup_timeout = 300.0\n")
    ctl = subprocess.Popen([sys.executable, "-m", "eha_ctrl.cli", "run", "--config", str(cfg),
                            "--interface", "socketcan", "--channel", "vcan0", "--lockstep",
                            "--max-steps", str(N), "--inverter", "cia402", "--valves", "mapped",
                            "--valve-mapping", mapping], stdout=subprocess.PIPE, text=True)
    rig = subprocess.Popen([sys.executable, "-m", "hil", "rig", "--interface", "socketcan",
                            "--channel", "vcan0", "--lockstep", "--x0", "0.1", "--force0",
                            "-20000", "--max-periods", str(N), "--inverter", "cia402",
                            "--valves", f"mapped:{mapping}"], stdout=subprocess.PIPE, text=True)
    got: list[can.Message] = []
    try:
        assert rig.stdout is not None and ctl.stdout is not None
        assert rig.stdout.readline().strip() == "rig ready"
        assert ctl.stdout.readline().strip() == "controller ready"  # drives started
        tx = Transmitter(bus, Codec())
        for k in range(N):
            tx.send(MOTION_REQ, motion_request_signals(Request(v=v_of(k * 1e-3))))
            tx.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -20e3})
            tx.send("HOST_Sync", {"Sync_Counter": k})
            while True:
                m = bus.recv(timeout=120.0)
                assert m is not None, f"period {k}: no CTRL_Status"
                got.append(m)
                if m.arbitration_id == 0x300:
                    break
        assert rig.wait(timeout=120) == 0
        assert ctl.wait(timeout=120) == 0
    finally:
        for p in (rig, ctl):
            if p is not None and p.poll() is None:
                p.kill()
        bus.shutdown()
    frames = [(m.arbitration_id, bytes(m.data)) for m in got if m.arbitration_id in IDS]
    assert len(frames) >= len(ref) - 8
    assert frames == ref[:len(frames)]
