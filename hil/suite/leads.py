"""Sweep the speed leads of the Diff swap (``sync.speed_lead_*``) on a rig.

    python -m hil tune-leads [--params FILE] [--rig FILE] [--leads 0:0.036:0.004]
                             [--switch q1_q2,...] [--velocity 0.15,...]
                             [--scheduler tcp://HOST:8786] [--json OUT.json]

At a force switch with a Diff swap (Q1>Q2, Q2>Q1, Q3>Q4, Q4>Q3) the pump speed has to
change by the area ratio; how long before the new Diff valve opens that change starts
(the lead) is a table over |v| per switch (``sync.lead_velocities``). For every switch and
table velocity each candidate lead is run on that switch's force-reversal cases of the
synthetic suite at that velocity (every ΔF), closed loop in-process on the rig. A lead is
eligible when all those cases pass; the chosen one has the lowest worst peak velocity
deviation over the cases with ΔF at most the suite's peak limit ΔF (ties: the shorter
lead). Leads beyond the whole BREAK (``actuator.diff_switch_time + sync.diff_margin``)
act as that one and are not run twice.

Prints the chosen tables as TOML lines for the ``[sync]`` table of the controller file
and, with ``--json``, writes every point. Exit status 1 if a cell has no eligible lead.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from eha_ctrl.errors import ParamError
from eha_ctrl.params import ControllerParams, load_params

#: switch key of the ``speed_lead_<key>`` tables -> the force-reversal group of the suite
SWITCHES = {"q1_q2": "fr_Q1-Q2", "q2_q1": "fr_Q2-Q1", "q3_q4": "fr_Q3-Q4", "q4_q3": "fr_Q4-Q3"}


def with_lead(p: ControllerParams, switch: str, index: int, lead: float) -> ControllerParams:
    """``p`` with entry ``index`` of the ``speed_lead_<switch>`` table set to ``lead`` [s]."""
    name = f"speed_lead_{switch}"
    tab = list(getattr(p.sync, name))
    tab[index] = lead
    change: dict[str, Any] = {name: tuple(tab)}
    return dataclasses.replace(p, sync=dataclasses.replace(p.sync, **change))


def cases_for(switch: str, speed: float, suite_path: str | None = None) -> list[str]:
    """Names of the suite's force-reversal cases of ``switch`` at |v| = ``speed`` [m/s]."""
    from hil.suite.cases import load_suite

    group = SWITCHES[switch]
    return [c.name for c in load_suite(suite_path).cases
            if c.spec.group == group and math.isclose(abs(c.spec.v0), speed, abs_tol=1e-6)]


def run_point(point: dict[str, Any]) -> dict[str, Any]:
    """Run one (switch, velocity, lead) point: its cases' verdicts and peak deviations."""
    from hil.harness.closed_loop import run
    from hil.plant.params import load_rig
    from hil.suite.cases import load_suite
    from hil.suite.metrics import evaluate

    p = with_lead(load_params(point["params"]), point["switch"], point["index"], point["lead"])
    rig = load_rig(point["rig"])
    suite = load_suite(point["suite"])
    rows = []
    for name in point["cases"]:
        c = suite.case(name)
        m = evaluate(c, run(c.velocity, c.force, c.duration, x0=c.spec.x0, params=p, rig=rig))
        rows.append({"case": name, "df_N": c.spec.df, "passed": bool(m["passed"]),
                     "peak_mm_s": m["peak_velocity_deviation_mm_s"],
                     "judged": c.spec.df <= c.timing.peak_limit_df})
    return {**{k: point[k] for k in ("switch", "index", "speed", "lead")}, "cases": rows}


def choose(points: Sequence[dict[str, Any]]) -> float | None:
    """The lead of one cell (see module doc), or None if no lead lets every case pass."""
    ok = [pt for pt in points if all(r["passed"] for r in pt["cases"])]
    if not ok:
        return None

    def worst(pt: dict[str, Any]) -> float:
        return max((r["peak_mm_s"] for r in pt["cases"] if r["judged"]), default=0.0)

    best = min(ok, key=lambda pt: (round(worst(pt), 6), pt["lead"]))
    return float(best["lead"])


def _leads(text: str) -> list[float]:
    try:
        lo, hi, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise ParamError(f"--leads: expected START:STOP:STEP in s, e.g. 0:0.036:0.004, but "
                         f"got {text!r}") from None
    if not (0.0 <= lo <= hi <= 0.2 and step > 0.0):
        raise ParamError(f"--leads: expected 0 <= START <= STOP <= 0.2 s and STEP > 0, but got "
                         f"{text!r}")
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return [round(lo + i * step, 6) for i in range(n)]


def tune_leads_main(argv: list[str]) -> int:
    from hil.harness.sweep import sweep

    ap = argparse.ArgumentParser(prog="python -m hil tune-leads",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, help="controller parameter file (default: reference)")
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    ap.add_argument("--suite", type=Path, help="suite file (default: the synthetic suite)")
    ap.add_argument("--leads", default="0:0.036:0.004", help="candidate leads START:STOP:STEP [s]")
    ap.add_argument("--switch", default=",".join(SWITCHES), help="switches, comma-separated")
    ap.add_argument("--velocity", default="", help="table velocities [m/s] (default: all)")
    ap.add_argument("--scheduler", help="a Dask scheduler address (default: local processes)")
    ap.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    ap.add_argument("--json", type=Path, help="write every point here")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    base = load_params(args.params)  # validated before anything runs
    if args.rig is not None:
        from hil.plant.params import load_rig

        load_rig(args.rig)
    switches = [s.strip() for s in args.switch.split(",") if s.strip()]
    for s in switches:
        if s not in SWITCHES:
            raise ParamError(f"--switch: expected some of {sorted(SWITCHES)}, but got {s!r}")
    speeds = list(base.sync.lead_velocities)
    if args.velocity:
        try:
            want = [float(v) for v in args.velocity.split(",")]
        except ValueError:
            raise ParamError(f"--velocity [m/s]: expected numbers, but got "
                             f"{args.velocity!r}") from None
        for v in want:
            if not any(math.isclose(v, s, abs_tol=1e-6) for s in speeds):
                raise ParamError(f"--velocity [m/s]: expected one of sync.lead_velocities "
                                 f"{speeds}, but got {v}")
        speeds = [s for s in speeds if any(math.isclose(v, s, abs_tol=1e-6) for v in want)]
    cap = base.actuator.diff_switch_time + base.sync.diff_margin
    leads = sorted({min(L, round(cap, 6)) for L in _leads(args.leads)})
    suite = str(args.suite) if args.suite else None
    points = []
    for s in switches:
        for i, v in enumerate(base.sync.lead_velocities):
            if v not in speeds:
                continue
            names = cases_for(s, v, suite)
            if not names:
                raise ParamError(f"suite: expected force-reversal cases of {SWITCHES[s]} at "
                                 f"|v| = {v} m/s (sync.lead_velocities), but found none")
            points += [{"switch": s, "index": i, "speed": v, "lead": L, "cases": names,
                        "params": str(args.params) if args.params else None,
                        "rig": str(args.rig) if args.rig else None, "suite": suite}
                       for L in leads]
    results = sweep(run_point, points, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.no_progress, desc="leads")
    missing = []
    for s in switches:
        tab = list(getattr(base.sync, f"speed_lead_{s}"))
        for i, v in enumerate(base.sync.lead_velocities):
            if v not in speeds:
                continue
            lead = choose([r for r in results if r["switch"] == s and r["index"] == i])
            if lead is None:
                missing.append(f"{s} at {v} m/s")
            else:
                tab[i] = lead
        print(f"speed_lead_{s} = [{', '.join(f'{x:.3f}' for x in tab)}]  # [s]")
    if args.json is not None:
        from eha_ctrl.paramfile import write_atomic

        write_atomic(args.json, json.dumps(results, indent=1) + "\n")
    if missing:
        print(f"no lead lets every case pass: {', '.join(missing)} (table entry kept)")
        return 1
    return 0
