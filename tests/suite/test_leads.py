"""``python -m hil tune-leads``: each cell's window of passing leads, the line through the
windows nearest their middles, a real sweep of one cell, and bad input named."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from eha_ctrl.errors import ParamError
from hil.suite.leads import cases_for, fit_line, speeds_of, tune_leads_main, window

CAP = 0.031  # the reference rig's whole BREAK [s]


def _pt(lead: float, *passed: bool) -> dict:
    return {"lead": lead, "cases": [{"passed": p} for p in passed]}


def test_a_window_is_the_widest_run_of_passing_leads_open_at_zero_and_the_break() -> None:
    pts = [_pt(0.0, True, True), _pt(0.004, True, False), _pt(0.008, True, True),
           _pt(0.012, True, True), _pt(0.016, True, True), _pt(0.031, False, True)]
    assert window(pts, CAP) == (0.008, 0.016)  # 0 alone is the shorter run
    assert window([_pt(0.0, True), _pt(0.004, True), _pt(0.008, False)], CAP) == (
        -math.inf, 0.004)  # from the first candidate: any shorter lead acts as 0
    assert window([_pt(0.028, False), _pt(0.031, True)], CAP) == (0.031, math.inf)
    assert window([_pt(0.0, False)], CAP) is None


def test_the_line_lies_inside_every_window_nearest_the_narrow_ones_middles() -> None:
    # the reference rig's Q1>Q2 windows: only a falling line goes through all three
    cells = [(0.0059, (0.031, math.inf)), (0.0129, (0.028, math.inf)),
             (0.0290, (-math.inf, 0.020))]
    off, gain, depth = fit_line(cells, CAP, 0.004)
    assert depth >= 0.0 and gain < 0.0
    leads = [min(CAP, max(0.0, off + gain * t)) for t, _ in cells]
    assert leads[0] == CAP and leads[1] == pytest.approx(0.0295, abs=5e-4)  # the middles
    assert leads[2] == pytest.approx(0.010, abs=2e-3)  # the wide window pulls little
    # a cell that passes any lead does not bend the line: a constant at the narrow middle
    off, gain, depth = fit_line([(0.006, (-math.inf, math.inf)), (0.013, (0.004, 0.012))],
                                CAP, 0.004)
    assert gain == 0.0 and off == pytest.approx(0.008) and depth == pytest.approx(0.004)
    # windows no line goes through: a negative depth
    _, _, depth = fit_line([(0.006, (0.02, 0.021)), (0.007, (0.0, 0.001)),
                            (0.008, (0.02, 0.021))], CAP, 0.004)
    assert depth < 0.0


def test_cells_of_a_switch_are_the_suites_velocities() -> None:
    assert speeds_of("q1_q2") == [0.05, 0.1, 0.15]
    assert cases_for("q1_q2", 0.15) == [f"fr_Q1-Q2_v+150_dF{d}" for d in (0, 2, 5, 10)]
    assert cases_for("q4_q3", 0.05) == [f"fr_Q4-Q3_v-50_dF{d}" for d in (0, 2, 5, 10)]


def test_sweep_of_one_cell_on_the_reference_rig(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # Q3>Q4 at 50 mm/s: with no lead every case passes; a 28 ms lead overshoots past 25 mm/s
    out = tmp_path / "leads.json"
    rc = tune_leads_main(["--switch", "q3_q4", "--velocity", "0.05", "--leads", "0:0.028:0.028",
                          "--workers", "1", "--no-progress", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert text.startswith("speed_lead_offset = [")
    assert "q3_q4 at 0.050 m/s: T_ramp 5.9 ms, passing leads 0*..0 ms" in text
    pts = json.loads(out.read_text())
    assert [p["lead"] for p in pts] == [0.0, 0.028]
    assert all(r["passed"] for r in pts[0]["cases"])
    assert not all(r["passed"] for r in pts[1]["cases"])


@pytest.mark.parametrize("args, word", [
    (["--leads", "1:2"], "--leads"),
    (["--leads", "0:0.3:0.01"], "--leads"),
    (["--switch", "q9"], "--switch"),
    (["--velocity", "0.07"], "--velocity"),
])
def test_bad_arguments_are_named(args: list[str], word: str) -> None:
    with pytest.raises(ParamError, match=word):
        tune_leads_main(args)
