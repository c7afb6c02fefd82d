"""``python -m hil tune-leads``: the speed-lead sweep picks the passing lead with the lowest
worst peak deviation, and names bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eha_ctrl.errors import ParamError
from hil.suite.leads import cases_for, choose, tune_leads_main


def _pt(lead: float, *rows: tuple[bool, float, bool]) -> dict:
    return {"lead": lead, "cases": [{"passed": p, "peak_mm_s": pk, "judged": j}
                                    for p, pk, j in rows]}


def test_choose_takes_the_lowest_worst_judged_peak_of_the_leads_that_pass() -> None:
    pts = [_pt(0.0, (True, 20.0, True), (True, 40.0, False)),
           _pt(0.01, (True, 12.0, True), (True, 45.0, False)),
           _pt(0.02, (False, 5.0, True), (True, 10.0, False)),
           _pt(0.03, (True, 12.0, True), (True, 1.0, False))]
    assert choose(pts) == 0.01  # 0.02 fails a case; 0.03 ties with 0.01: the shorter
    assert choose([_pt(0.0, (False, 1.0, True))]) is None


def test_cases_of_a_switch_at_a_table_velocity() -> None:
    assert cases_for("q1_q2", 0.15) == [f"fr_Q1-Q2_v+150_dF{d}" for d in (0, 2, 5, 10)]
    assert cases_for("q4_q3", 0.05) == [f"fr_Q4-Q3_v-50_dF{d}" for d in (0, 2, 5, 10)]


def test_sweep_of_one_cell_on_the_reference_rig(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # Q3>Q4 at 50 mm/s: with no lead every case passes; a 28 ms lead overshoots past 25 mm/s
    out = tmp_path / "leads.json"
    rc = tune_leads_main(["--switch", "q3_q4", "--velocity", "0.05", "--leads", "0:0.028:0.028",
                          "--workers", "1", "--no-progress", "--json", str(out)])
    assert rc == 0
    assert capsys.readouterr().out.strip().startswith("speed_lead_q3_q4 = [0.000, ")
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
