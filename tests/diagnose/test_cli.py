"""The diagnose command: outputs, exit status, atomic writes."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from diagnosis import emps
from diagnosis.cli import diagnose_main
from diagnosis.synth import MoveProfile, synthesise
from eha_ctrl.provenance import project_version
from hil.rigmodel.cli import diagnose_main as hil_diagnose_main
from recordings.csvfile import to_csv_text


@pytest.fixture(scope="module")
def csv_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rec = synthesise({"coulomb_friction": {"Fc": 10.0}}, profile=MoveProfile(duration=5.0),
                     seed=2)
    f = tmp_path_factory.mktemp("rec") / "axis.csv"
    f.write_text(to_csv_text(rec))
    return f


@pytest.mark.slow
def test_json_and_report(csv_recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "out" / "d.json"
    rep = tmp_path / "rep"
    rc = diagnose_main([str(csv_recording), "--model", "emps", "--json", str(out),
                        "--report", str(rep), "--workers", "1"])
    assert rc == 0
    s = json.loads(out.read_text())
    assert [e["id"] for e in s["effects"]] == ["coulomb_friction"]
    p = s["effects"][0]["params"]["Fc"]
    assert p["unit"] == "N" and p["value"] == pytest.approx(10.0, rel=0.1) and p["stderr"] > 0
    assert s["effects"][0]["heldout_gain_pct"] > 2.0
    w = s["mismatch"]["windows"]
    assert w and set(w[0]) == {"start_s", "end_s", "channel", "share_pct"}
    assert all(a["share_pct"] >= b["share_pct"] for a, b in zip(w, w[1:], strict=False))
    assert s["mismatch"]["regimes"]
    assert s["fit"]["after"]["qm"] < s["fit"]["before"]["qm"]
    for name in ("report.md", "model.toml", "summary.json", "overlay.png",
                 "residuals_before.png", "regimes.png"):
        assert (rep / name).stat().st_size > 0
    assert "[effects.coulomb_friction]" in (rep / "model.toml").read_text()
    prov = s["provenance"]
    assert prov["parameter_files"]["recording"]["sha256"] == _sha256(csv_recording)
    assert prov["parameter_files"]["model"]["sha256"] == _sha256(emps.NOMINAL_TOML)
    assert prov["version"] == project_version() and "--json" in prov["command"]
    assert json.loads((rep / "summary.json").read_text())["provenance"] == prov
    assert "sha256" in (rep / "report.md").read_text()
    # the updated model file is loadable and, run again, names nothing
    rc = diagnose_main([str(csv_recording), "--model", str(rep / "model.toml"),
                        "--json", str(out), "--workers", "1"])
    s = json.loads(out.read_text())
    assert rc == 0 and s["effects"] == []
    model = s["provenance"]["parameter_files"]["model"]
    assert model == {"path": str((rep / "model.toml").resolve()),
                     "sha256": _sha256(rep / "model.toml")}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["nope.mat"], "does not exist"),
        (["x.txt"], "expected a suffix"),
        ([], "required"),
        (["a.csv", "--model", "nosuch"], "expected emps or a model file"),
    ],
)
def test_bad_input_exits_2_with_one_line(args: list[str], fragment: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o.json"
    rc = diagnose_main([*args, "--json", str(out)])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and fragment in err
    assert not out.exists()


def test_hil_command_knows_the_rig_model(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert hil_diagnose_main(["a.csv", "--model", "nosuch"]) == 2
    assert "expected emps, rig or a model file" in capsys.readouterr().err


def test_truncated_csv_names_the_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.csv"
    f.write_text("t [s],qg [m],qm [m],vir [V]\n0,0,0,0\n0.001,0,0\n")
    assert diagnose_main([str(f)]) == 2
    assert "line 3: expected 4 fields, but got 3" in capsys.readouterr().err


def test_rig_model_on_a_recording_without_rig_channels(
        csv_recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert hil_diagnose_main([str(csv_recording), "--model", "rig"]) == 2
    err = capsys.readouterr().err
    assert "expected some of the model outputs" in err and str(csv_recording) in err
