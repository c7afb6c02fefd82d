"""The controller killed under 45 kN while moving: the drives' own command timeouts
(50 ms) stop the motor and de-energise the valves, the LH poppets hold the load, and a
restarted controller returns to service after the host's reset.

Counted in rig periods, never on the wall clock. Budget from the last command seen on
the bus to the inverter's timeout stop: 50 periods (the drive timeout) plus 3 periods of
bus ordering (the command acts one period later, the state is published after the step).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from hil.faults.kill import run_kill

BUDGET = 50 + 3


def _check(res):
    why = json.dumps(res if isinstance(res, dict) else res.__dict__)
    r = res if isinstance(res, dict) else res.__dict__
    assert r["moved_before_mm"] > 2.0, why  # it was moving when killed
    assert r["timeout_periods"] is not None and r["timeout_periods"] <= BUDGET, why
    assert r["drift_mm"] <= 1.0, why
    assert r["recovered"], why


def test_stopped_controller_thread_drives_hold():
    """Stand-in for SIGKILL: the controller is a thread that just stops sending (no HOLD
    frame, no goodbye); rig and controller threads in lockstep on python-can virtual."""
    _check(run_kill("virtual", "faults-kill", threads=True))


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="real processes on udp_multicast need a private network "
                    "namespace (root, unshare)")
def test_sigkill_daemon_processes_netns():
    """Rig and daemon as real processes on udp_multicast, in a private network namespace;
    the daemon gets SIGKILL. They step on the host's SYNC: three Python processes at
    1 kHz real time on a shared two-core machine miss 30 ms now and then, and the daemon
    would hold on stale inputs before the kill is reached (``python -m hil.faults.kill
    --netns`` without ``--lockstep`` runs the real-time variant by hand)."""
    p = subprocess.run([sys.executable, "-m", "hil.faults.kill", "--netns", "--lockstep"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    _check(json.loads(p.stdout.strip().splitlines()[-1]))


@pytest.mark.vcan
def test_sigkill_daemon_processes_vcan():
    """The same over a real SocketCAN vcan0 (inside the vcan VM: scripts/test-vcan
    tests/faults/test_kill.py)."""
    _check(run_kill("socketcan", "vcan0"))
