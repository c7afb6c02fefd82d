"""Metrics, cycle runs (open and closed loop), efficiency-map points and the CLI functions."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hil.cycles import load_builtin
from hil.cycles.cli import cycle_main, efficiency_map_main, grid_main, losses_main
from hil.cycles.effmap import REFERENCE_MAP, map_cases, peak_efficiency, run_point
from hil.cycles.metrics import delay_ms, itae, rmse_mm
from hil.cycles.runner import closed_loop_available, evaluate, run_cycle
from hil.cycles.scaling import REFERENCE_SCALING, ScaledCycle, to_rig
from hil.plant.params import default_rig_path, load_rig

RIG = load_rig()


def _head(sc: ScaledCycle, seconds: float) -> ScaledCycle:
    n = int(round(seconds / REFERENCE_SCALING.period))
    return dataclasses.replace(sc, t=sc.t[:n], x=sc.x[:n], v=sc.v[:n], force=sc.force[:n])


ARM = to_rig(load_builtin("1.8t_dig_dump_arm"), RIG, REFERENCE_SCALING)


def test_metrics_against_closed_forms() -> None:
    t = np.arange(0.0, 10.0, 1e-3)
    ref = np.zeros_like(t)
    x = np.full_like(t, 0.002)
    assert rmse_mm(ref, x) == pytest.approx(2.0)
    assert itae(t, ref, x) == pytest.approx(0.002 * t[-1] ** 2 / 2, rel=1e-9)
    s = np.sin(2 * np.pi * 0.3 * t) + 0.3 * np.sin(2 * np.pi * 1.1 * t)
    late = np.interp(t - 0.0371, t, s)
    assert delay_ms(t, s, late, max_lag=0.3) == pytest.approx(37.1, abs=0.3)
    assert delay_ms(t, s, s, max_lag=0.3) == pytest.approx(0.0, abs=0.05)
    assert delay_ms(t, late, s, max_lag=0.3) == pytest.approx(-37.1, abs=0.3)
    with pytest.raises(ValueError, match="constant"):
        delay_ms(t, ref, x, max_lag=0.3)


def test_open_loop_cycle_energies_match_the_plant() -> None:
    """Feed-forward run of the first 14 s: the boundary energies of the run agree with the
    plant's integrated electric and rod energies, the loss with its components."""
    sc = _head(ARM, 14.0)
    run = run_cycle(sc, RIG, mode="open", p_acc0=3e5, seed=0)
    m = evaluate(run, RIG, max_lag=0.5)
    e = m.energies
    assert e.elec_net == pytest.approx(run.energy["electric"], rel=0.01)
    assert e.cyl_in + e.cyl_out == pytest.approx(run.energy["load"], rel=0.01)
    from hil.cycles.energy import loss_breakdown

    lb = loss_breakdown(run.energy, stored_change=run.stored_change,
                        eha_stored_change=run.eha_stored_change)
    assert e.loss - run.eha_stored_change == pytest.approx(lb.eha_loss, rel=0.02)
    assert 0.0 < e.as_dict()["eta2"] < 1.0 and e.as_dict()["dr"] > 0.0
    # the estimated accumulator flow is close to the true one over a cycle
    assert m.energies_estimate.acc_in == pytest.approx(e.acc_in, rel=0.1)


@pytest.mark.skipif(bool(closed_loop_available()), reason="closed loop not importable")
def test_closed_loop_tracks_the_first_13_s_of_the_arm_cycle() -> None:
    sc = _head(ARM, 13.0)
    run = run_cycle(sc, RIG, mode="closed", p_acc0=3e5, seed=0)
    assert not run.error
    m = evaluate(run, RIG, max_lag=0.5)
    assert m.rmse_mm <= 10.0
    assert 0.0 <= m.delay_ms <= 60.0
    assert set(np.unique(run.quadrant)) >= {0.0, 1.0, 4.0}  # hold, dig (Q1), arm out (Q4)


def test_efficiency_points_are_physical() -> None:
    cases = map_cases(speeds=(0.1,), forces=(2.5e3, 30e3), quadrants=("Q1", "Q3"), driver="open")
    res = [run_point(c) for c in cases]
    for r in res:
        assert r["valid"] and 0.0 < r["eta"] < 1.0
        assert abs(r["v"]) == pytest.approx(0.1, rel=0.05)
        # the point's power balance: E_in = E_out + loss, loss > 0
        ins = sum(p for p in (r["p_mech"], r["p_elec"], r["p_acc"]) if p > 0)
        outs = -sum(p for p in (r["p_mech"], r["p_elec"], r["p_acc"]) if p < 0)
        assert outs / ins == pytest.approx(r["eta"], rel=1e-9)
    # efficiency rises with load (friction and no-load losses weigh less)
    assert res[1]["eta"] > res[0]["eta"] + 0.1 and res[3]["eta"] > res[2]["eta"] + 0.1
    peak = peak_efficiency(res)
    assert math.isnan(peak["Q2"]) and peak["Q1"] == round(100 * res[1]["eta"], 1)


def test_a_point_the_rig_cannot_load_is_invalid() -> None:
    """Retracting at 0.2 m/s the rig's servovalve cannot keep up the pushing force."""
    r = run_point(map_cases(speeds=(0.2,), forces=(20e3,), quadrants=("Q4",), driver="open")[0])
    assert not r["valid"] and abs(r["force"]) < (1 - REFERENCE_MAP.force_tolerance) * 20e3


def test_cli_bad_input_is_one_line_and_status_2(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t [s], x [m], F [N]\n0, 0.1, 0\n0.001, x, 0\n")
    cases = [
        (cycle_main, ["--cycle", str(bad)], f"{bad}: line 3: column 2 (x)"),
        (cycle_main, ["--cycle", "no_such_cycle"], "--cycle: expected one of"),
        (cycle_main, ["--mode", "halfway"], "--mode: expected one of"),
        (grid_main, ["--levels", "0.5,2"], "--levels: expected values in"),
        (efficiency_map_main, ["--speeds", "fast"], "--speeds: expected comma-separated"),
        (efficiency_map_main, ["--speeds", "0.9"], "expected a stroke long enough"),
        (losses_main, ["--rig", str(tmp_path / "none.toml")], "none.toml"),
        (grid_main, ["--workers", "two"], "--workers: invalid int value"),
        (grid_main, ["--workers", "2", "--scheduler", "tcp://x:1"], "--workers: expected"),
        (cycle_main, ["--colour", "red"], "unrecognized arguments: --colour"),
    ]
    for fn, argv, text in cases:
        out = tmp_path / "out"
        assert fn([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and text in err, err
        assert not out.exists()


def test_cli_writes_png_markdown_json(tmp_path: Path) -> None:
    out = tmp_path / "map"
    assert efficiency_map_main(["--speeds", "0.05,0.1", "--forces", "10000,30000",
                                "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    data = json.loads((out / "efficiency_map.json").read_text())
    assert set(data["eff_peak_pct"]) == {"Q1", "Q2", "Q3", "Q4"}
    assert (out / "efficiency_map.png").stat().st_size > 10_000
    assert "| Q1 |" in (out / "efficiency_map.md").read_text()
    out = tmp_path / "losses"
    assert losses_main(["--bench", "--out", str(out)]) == 0
    data = json.loads((out / "losses.json").read_text())
    assert data["eha_closure"] <= 0.01 and data["closure"] <= 0.01
    assert sorted(p.name for p in out.iterdir()) == ["losses.json", "losses.md", "losses.png"]
    rig = data["provenance"]["parameter_files"]["rig"]
    assert rig["sha256"] == hashlib.sha256(default_rig_path().read_bytes()).hexdigest()
    assert rig["sha256"][:16] in (out / "losses.md").read_text()
