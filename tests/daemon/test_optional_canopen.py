"""A plain install (no ``canopen`` extra) runs the daemon with its own drive protocol, and
``--inverter cia402`` then fails with one line naming the extra (exit status 2).

``canopen`` is blocked in a fresh interpreter (``sys.modules['canopen'] = None``, as if
not installed); the daemon runs on python-can's ``virtual`` interface.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MESSAGE = ("--inverter cia402: needs the optional package canopen: "
           "pip install 'eha-ctrl[canopen]'")


def _daemon(*args: str) -> subprocess.CompletedProcess[str]:
    code = ("import sys\n"
            "sys.modules['canopen'] = None\n"
            "from eha_ctrl.cli import main\n"
            "rc = main(sys.argv[1:])\n"
            "loaded = [m for m, v in sys.modules.items() if m.split('.')[0] == 'canopen' and v]\n"
            "print('canopen loaded:', loaded)\n"
            "raise SystemExit(rc)\n")
    return subprocess.run([sys.executable, "-c", code, "run", "--interface", "virtual",
                           "--channel", "eha-optional-canopen", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_the_own_protocol_runs_without_canopen() -> None:
    res = _daemon("--duration", "0.2")
    assert res.returncode == 0, res.stderr
    assert "controller ready" in res.stdout
    assert "canopen loaded: []" in res.stdout


def test_cia402_without_canopen_names_the_extra() -> None:
    res = _daemon("--inverter", "cia402", "--duration", "0.2")
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [f"eha-ctrl: error: {MESSAGE}"]
    assert "controller ready" not in res.stdout
