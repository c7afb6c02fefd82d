"""The rig's command line as a user runs it (a real subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hil.plant.params import default_rig_path


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hil", *args], capture_output=True, text=True,
                          timeout=600)


def test_simulate_writes_plot_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    r = run("simulate", "--duration", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulated_s"] == 2.0
    assert summary["min_abs_pressure_bar"] > 0.02
    assert (out / "trace.png").stat().st_size > 10_000


def test_bad_rig_file_one_line_exit_2_nothing_written(tmp_path: Path) -> None:
    bad = tmp_path / "rig.toml"
    bad.write_text(default_rig_path().read_text().replace("bulk_modulus = 1.2e9",
                                                          "bulk_modulus = -5"))
    out = tmp_path / "out"
    r = run("simulate", "--rig", str(bad), "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "key 'oil.bulk_modulus' [Pa]: expected 10000000.0 <= value <= 10000000000.0" in lines[0]
    assert not out.exists()
    r = run("check", str(bad))
    assert r.returncode == 2 and "oil.bulk_modulus" in r.stderr


def test_unknown_command_exit_2() -> None:
    r = run("frobnicate")
    assert r.returncode == 2 and "unknown command" in r.stderr
