"""The daemon as a real process: SIGTERM takes the actuator to HOLD, then it exits 0.

Runs on python-can ``udp_multicast`` inside a private network namespace (loopback only),
since the host kernel has no CAN; needs root and ``unshare``. No rig answers here, so the
supervisor already holds for absent inputs: the test checks that the loop runs, that the
signal ends it with HOLD commands on the bus (motor 0, LH and Diff valves off) and exit 0.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PROBE = Path(__file__).with_name("sigterm_probe.py")
NETNS = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None
                    or os.environ.get("EHA_IN_VCAN_VM") == "1",
                    reason="needs root and unshare for a private network namespace")
def test_sigterm_sends_hold_and_exits_cleanly() -> None:
    r = subprocess.run(["unshare", "-n", "sh", "-c", f"{NETNS} && exec {sys.executable} {PROBE}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["ready"] == "controller ready"
    assert out["seen"] > 100  # the 1 kHz loop was running
    assert out["rc"] == 0, out["stderr_tail"]
    inv, valves = out["last"]["CTRL_InverterCmd"], out["last"]["CTRL_ValveCmd"]
    assert inv["InvCmd_SpeedReq"] == 0.0  # motor to zero speed
    assert valves["ValveCmd_LhPist"] == 0.0 and valves["ValveCmd_LhRod"] == 0.0  # LH closed
    assert valves["ValveCmd_DiffPist"] == 0 and valves["ValveCmd_DiffRod"] == 0
    assert "going to HOLD" in out["stderr_tail"] or "signal" in out["stderr_tail"]
