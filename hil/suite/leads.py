"""Fit the speed leads of the Diff swap (``sync.speed_lead_offset``, ``_gain``) on a rig.

    python -m hil tune-leads [--params FILE] [--rig FILE] [--leads 0:0.036:0.004]
                             [--switch q1_q2,...] [--velocity 0.15,...]
                             [--scheduler tcp://HOST:8786] [--json OUT.json]

At a force switch with a Diff swap (Q1>Q2, Q2>Q1, Q3>Q4, Q4>Q3) the pump speed has to
change by the area ratio; how long before the new Diff valve opens that change starts
(the lead) is offset + gain * T_ramp per switch, T_ramp the drive's speed-ramp time at
the velocity (:func:`eha_ctrl.speed_lead.ramp_time`). The fit:

1. **Windows.** For every switch and every velocity of that switch's force-reversal cases
   in the suite (a cell), each candidate lead is run on the cell's cases (every ΔF),
   closed loop in-process on the rig. The cell's window is the widest run of neighbouring
   candidates with which every case passes. A window that begins at the first candidate
   (0) stands for every shorter lead too (a lead below 0 acts as 0); one that ends at the
   whole BREAK (``actuator.diff_switch_time + sync.diff_margin``) for every longer one.
   Candidates beyond the BREAK act as the BREAK and are not run twice.
2. **Line.** Per switch, the (offset, gain) whose leads (as the controller applies them:
   within 0 and the BREAK) lie inside every window of the switch and nearest their middles,
   each cell weighted by 1/its window's width (at least the candidates' spacing): a narrow
   window binds, a wide one pulls little and one that passes any lead not at all (ties: the
   smallest |gain|, then the smallest |offset|). Searched on a grid of :data:`GAINS` x
   :data:`OFFSETS`.

Prints the line per switch as TOML lines for the ``[sync]`` table of the controller file,
with each cell's window and the line's lead there, and, with ``--json``, writes every
point. Exit status 1 if a cell has no passing lead or no line lies inside every window of
a switch (the file's entry is then printed unchanged).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from eha_ctrl.errors import ParamError
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.speed_lead import ramp_time, switch_index
from eha_ctrl.types import Quadrant

#: switch key of the ``speed_lead_<key>`` tables -> the force-reversal group of the suite
SWITCHES = {"q1_q2": "fr_Q1-Q2", "q2_q1": "fr_Q2-Q1", "q3_q4": "fr_Q3-Q4", "q4_q3": "fr_Q4-Q3"}


#: the grid the line is searched on: gains [-] and offsets [s]
GAINS = np.round(np.arange(-3.0, 3.0 + 1e-9, 0.01), 4)
OFFSETS = np.round(np.arange(-0.06, 0.1 + 1e-9, 0.0005), 6)


def lead_index(switch: str) -> int:
    """The entry of ``switch`` (``q1_q2`` ...) in ``sync.speed_lead_offset``/``_gain``."""
    return switch_index(Quadrant(int(switch[1])), Quadrant(int(switch[4])))


def with_lead(p: ControllerParams, switch: str, lead: float) -> ControllerParams:
    """``p`` with the lead of ``switch`` fixed at ``lead`` [s] for every velocity (offset
    ``lead``, gain 0)."""
    k = lead_index(switch)
    off, gain = list(p.sync.speed_lead_offset), list(p.sync.speed_lead_gain)
    off[k], gain[k] = lead, 0.0
    change: dict[str, Any] = {"speed_lead_offset": tuple(off), "speed_lead_gain": tuple(gain)}
    return dataclasses.replace(p, sync=dataclasses.replace(p.sync, **change))


def cases_for(switch: str, speed: float, suite_path: str | None = None) -> list[str]:
    """Names of the suite's force-reversal cases of ``switch`` at |v| = ``speed`` [m/s]."""
    from hil.suite.cases import load_suite

    group = SWITCHES[switch]
    return [c.name for c in load_suite(suite_path).cases
            if c.spec.group == group and math.isclose(abs(c.spec.v0), speed, abs_tol=1e-6)]


def speeds_of(switch: str, suite_path: str | None = None) -> list[float]:
    """The |v| [m/s] of the suite's force-reversal cases of ``switch``, increasing."""
    from hil.suite.cases import load_suite

    group = SWITCHES[switch]
    return sorted({round(abs(c.spec.v0), 6) for c in load_suite(suite_path).cases
                   if c.spec.group == group})


def run_point(point: dict[str, Any]) -> dict[str, Any]:
    """Run one (switch, velocity, lead) point: its cases' verdicts and peak deviations."""
    from hil.harness.closed_loop import run
    from hil.plant.params import load_rig
    from hil.suite.cases import load_suite
    from hil.suite.metrics import evaluate

    p = with_lead(load_params(point["params"]), point["switch"], point["lead"])
    rig = load_rig(point["rig"])
    suite = load_suite(point["suite"])
    rows = []
    for name in point["cases"]:
        c = suite.case(name)
        m = evaluate(c, run(c.velocity, c.force, c.duration, x0=c.spec.x0, params=p, rig=rig))
        rows.append({"case": name, "df_N": c.spec.df, "passed": bool(m["passed"]),
                     "peak_mm_s": m["peak_velocity_deviation_mm_s"],
                     "judged": c.spec.df <= c.timing.peak_limit_df})
    return {**{k: point[k] for k in ("switch", "speed", "lead")}, "cases": rows}


def window(points: Sequence[dict[str, Any]], cap: float) -> tuple[float, float] | None:
    """The window [s] of one cell (see module doc): (-inf or the first lead, the last lead or
    inf) of the widest run of neighbouring candidate leads with which every case passes;
    None if no lead does. ``cap``: the whole BREAK [s]."""
    pts = sorted(points, key=lambda pt: pt["lead"])
    ok = [all(r["passed"] for r in pt["cases"]) for pt in pts]
    best: tuple[int, int] | None = None
    i = 0
    while i < len(pts):
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(pts) and ok[j + 1]:
            j += 1
        if best is None or pts[j]["lead"] - pts[i]["lead"] > (
                pts[best[1]]["lead"] - pts[best[0]]["lead"]):
            best = (i, j)
        i = j + 1
    if best is None:
        return None
    lo, hi = float(pts[best[0]]["lead"]), float(pts[best[1]]["lead"])
    return (-math.inf if lo <= 0.0 else lo, math.inf if hi >= cap - 1e-9 else hi)


def fit_line(cells: Sequence[tuple[float, tuple[float, float]]], cap: float, step: float
             ) -> tuple[float, float, float]:
    """(offset [s], gain [-], depth [s]) of the line through the cells' windows (see module
    doc); ``cells``: (T_ramp [s], window [s]) each, ``cap`` the whole BREAK [s], ``step``
    the candidate leads' spacing [s]. The depth is the smallest distance of a cell's lead
    to its window's edges; negative: no line lies inside every window (then the line
    least outside is returned)."""
    g, o = np.meshgrid(GAINS, OFFSETS, indexing="ij")
    depth = np.full(g.shape, np.inf)
    cost = np.zeros(g.shape)
    for t, (lo, hi) in cells:
        lead = np.clip(o + g * t, 0.0, cap)  # as the controller applies it
        lo_e, hi_e = max(lo, 0.0), min(hi, cap)
        depth = np.minimum(depth, np.minimum(lead - lo_e, hi_e - lead))
        if math.isfinite(lo) or math.isfinite(hi):  # a window open at both ends: any lead
            cost += ((lead - 0.5 * (lo_e + hi_e)) / max(hi_e - lo_e, step)) ** 2
    inside = depth >= -1e-12
    key = np.where(inside, cost, np.inf) if inside.any() else -depth
    order = np.lexsort((np.abs(o).ravel(), np.abs(g).ravel(), np.round(key, 12).ravel()))
    k = int(order[0])
    return float(o.ravel()[k]), float(g.ravel()[k]), float(depth.ravel()[k])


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
    ap.add_argument("--velocity", default="",
                    help="only these of the suite's velocities [m/s] (default: all)")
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
    want: list[float] | None = None
    if args.velocity:
        try:
            want = [float(v) for v in args.velocity.split(",")]
        except ValueError:
            raise ParamError(f"--velocity [m/s]: expected numbers, but got "
                             f"{args.velocity!r}") from None
    suite = str(args.suite) if args.suite else None
    speeds: dict[str, list[float]] = {}
    for s in switches:
        have = speeds_of(s, suite)
        if not have:
            raise ParamError(f"suite: expected force-reversal cases of {SWITCHES[s]}, but "
                             "found none")
        if want is not None:
            for v in want:
                if not any(math.isclose(v, h, abs_tol=1e-6) for h in have):
                    raise ParamError(f"--velocity [m/s]: expected one of the suite's "
                                     f"{SWITCHES[s]} velocities {have}, but got {v}")
            have = [h for h in have if any(math.isclose(v, h, abs_tol=1e-6) for v in want)]
        speeds[s] = have
    cap = base.actuator.diff_switch_time + base.sync.diff_margin
    leads = sorted({min(L, round(cap, 6)) for L in _leads(args.leads)})
    step = min((b - a for a, b in zip(leads, leads[1:], strict=False)), default=cap)
    points = [{"switch": s, "speed": v, "lead": L, "cases": cases_for(s, v, suite),
               "params": str(args.params) if args.params else None,
               "rig": str(args.rig) if args.rig else None, "suite": suite}
              for s in switches for v in speeds[s] for L in leads]
    results = sweep(run_point, points, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.no_progress, desc="leads")
    failed = []
    off, gain = list(base.sync.speed_lead_offset), list(base.sync.speed_lead_gain)
    notes = []
    for s in switches:
        k = lead_index(s)
        cells = []
        for v in speeds[s]:
            w = window([r for r in results if r["switch"] == s and r["speed"] == v], cap)
            if w is None:
                failed.append(f"{s} at {v} m/s: no lead lets every case pass")
            else:
                cells.append((v, ramp_time(v, base), w))
        if len(cells) < len(speeds[s]):
            continue
        o, g, depth = fit_line([(t, w) for _, t, w in cells], cap, step)
        if depth < -1e-9:  # inside, up to rounding
            failed.append(f"{s}: no line lies inside every window (best {1e3 * depth:.1f} ms "
                          "outside)")
            continue
        off[k], gain[k] = o, g
        for v, t, (lo, hi) in cells:
            lead = min(cap, max(0.0, o + g * t))
            notes.append(f"#   {s} at {v:.3f} m/s: T_ramp {1e3 * t:.1f} ms, passing leads "
                         f"{_ms(lo, 0.0)}..{_ms(hi, cap)} ms, the line's {1e3 * lead:.1f} ms")
    print(f"speed_lead_offset = [{', '.join(f'{x:.4f}' for x in off)}]  # [s]")
    print(f"speed_lead_gain = [{', '.join(f'{x:.2f}' for x in gain)}]  # [-]")
    for line in notes:
        print(line)
    if args.json is not None:
        from eha_ctrl.paramfile import write_atomic

        write_atomic(args.json, json.dumps(results, indent=1) + "\n")
    if failed:
        print(f"not fitted (entry kept): {'; '.join(failed)}")
        return 1
    return 0


def _ms(edge: float, at_inf: float) -> str:
    """A window edge in ms; an open edge (inf) as the lead it acts as (0 or the BREAK)."""
    return f"{1e3 * (at_inf if math.isinf(edge) else edge):.0f}" + ("" if math.isfinite(edge)
                                                                      else "*")
