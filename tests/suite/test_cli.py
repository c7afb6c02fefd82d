"""replay CLI: checks --bus, writes report, summary.json and plots atomically."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from eha_ctrl.params import default_params_path
from eha_ctrl.provenance import project_version
from hil.plant.params import default_rig_path
from hil.suite.cases import SYNTHETIC
from hil.suite.cli import replay_main


def test_malformed_bus_is_a_usage_error(tmp_path: Path, capsys) -> None:
    assert replay_main(["--suite", "synthetic", "--out", str(tmp_path), "--bus", "vcan0"]) == 2
    err = capsys.readouterr().err
    assert "--bus 'vcan0'" in err and "INTERFACE:CHANNEL" in err
    assert not any(tmp_path.iterdir())


def test_a_bad_rig_file_fails_before_any_case_runs(tmp_path: Path, capsys) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("[pump]\nleakage = -1.0\n")
    out = tmp_path / "out"
    assert replay_main(["--suite", "synthetic", "--out", str(out), "--rig", str(rig),
                        "--cases", "45kN", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(rig) in err and "cases:" not in err
    assert not out.exists()


def test_unknown_cases_filter_is_a_usage_error(tmp_path: Path) -> None:
    assert replay_main(["--out", str(tmp_path), "--cases", "no_such_case"]) == 2


def test_replay_writes_report_summary_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "r"
    rc = replay_main(["--suite", "synthetic", "--out", str(out), "--cases", "vr_F0kN_v+1",
                      "--workers", "2", "--no-progress"])
    summary = json.loads((out / "summary.json").read_text())
    assert [m["case"] for m in summary] == ["vr_F0kN_v+100", "vr_F0kN_v+150"]
    for m in summary:
        for key in ("case", "expected_sequence", "sequence", "extra_switches",
                    "peak_velocity_deviation_mm_s", "settling_time_s", "min_abs_pressure_bar"):
            assert key in m
    assert rc == (0 if all(m["passed"] for m in summary) else 1)
    report = (out / "report.md").read_text()
    assert report.startswith("# Suite 'synthetic'")
    prov = json.loads((out / "provenance.json").read_text())
    files = prov["parameter_files"]
    assert set(files) == {"suite", "rig", "controller"}
    for name, path in (("suite", SYNTHETIC), ("rig", default_rig_path()),
                       ("controller", default_params_path())):
        assert files[name]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert files[name]["sha256"][:16] in report
    assert prov["version"] == project_version() and "vr_F0kN_v+1" in prov["command"]
    assert (out / "vr_v+100.png").stat().st_size > 1000
    assert not list(out.glob("*.tmp*"))
