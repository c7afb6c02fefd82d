"""The shipped synthetic suite in-process: pass counts and worst deviations per group.

    .venv/bin/python bench/suite.py [--workers 2] [--cases SUBSTRING] [--out DIR]

Runs the cases of ``hil/suite/synthetic.toml`` as ``python -m hil replay --suite synthetic``
does (controller + simulated rig in one process per worker, no bus) and prints, as the
last stdout line, a JSON object:

* ``passed``, ``total``: cases that pass every check of the suite, and all cases run;
* ``extra_switches``: quadrant switches beyond the expected sequences, summed over the
  cases; ``extra_switch_cases``: cases with at least one;
* ``rest_ms_min`` / ``rest_ms_max``: the shortest and longest rest at v ~ 0 over the cases
  whose valve set changes (expected rest) [ms];
* ``min_port_pressure_bar``: the lowest pump-port pressure of all cases [bar abs];
* ``groups``: per group (``vr_v+50`` ... ``fr_Q4-Q3``) ``passed``, ``total``,
  ``worst_peak_dev_mm_s`` (peak velocity deviation from the request inside the transition
  window), for force reversals ``worst_peak_dev_small_df_mm_s`` (0 < dF <= 5 kN, the cases
  judged on their peak), ``worst_late_dev_mm_s`` (after the 0.3 s settling time, from the
  request) and ``worst_late_dev_limited_mm_s`` (from the power-limited request, over the
  cases the controller limited);
* ``failed``: names of the failing cases with their reasons; ``wall_s``.

With ``--out DIR`` it also writes the suite's ``report.md``, ``summary.json`` and plots.
Exit status 0 (the figures are the result; a failing case shows in them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil.suite.cases import SYNTHETIC, load_suite  # noqa: E402
from hil.suite.runner import run_cases  # noqa: E402


def _worst(ms: list[dict[str, Any]], key: str) -> float | None:
    vals = [m[key] for m in ms if m.get(key) is not None]
    return round(max(vals), 1) if vals else None


def summary(metrics: list[dict[str, Any]]) -> dict[str, Any]:
    """The bench's figures from the suite's per-case metrics (``hil.suite.metrics.evaluate``)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for m in metrics:
        groups.setdefault(m["group"], []).append(m)
    out_groups: dict[str, dict[str, Any]] = {}
    for g, ms in groups.items():
        row: dict[str, Any] = {
            "passed": sum(bool(m["passed"]) for m in ms), "total": len(ms),
            "worst_peak_dev_mm_s": _worst(ms, "peak_velocity_deviation_mm_s"),
        }
        if ms[0]["kind"] == "force_reversal":
            small = [m for m in ms if 0.0 < m["df_kN"] <= 5.0]
            row["worst_peak_dev_small_df_mm_s"] = _worst(small, "peak_velocity_deviation_mm_s")
        row["worst_late_dev_mm_s"] = _worst(ms, "late_velocity_deviation_mm_s")
        limited = [m for m in ms if m["power_limited"]]
        row["power_limited_cases"] = len(limited)
        if limited:
            row["worst_late_dev_limited_mm_s"] = _worst(limited,
                                                        "late_deviation_from_limited_mm_s")
        out_groups[g] = row
    rests = [m["rest_s"] * 1e3 for m in metrics if m["rest_expected"]]
    ports = [m["min_abs_pressure_bar"] for m in metrics if m["min_abs_pressure_bar"] is not None]
    return {
        "passed": sum(bool(m["passed"]) for m in metrics),
        "total": len(metrics),
        "extra_switches": sum(int(m["extra_switches"]) for m in metrics),
        "extra_switch_cases": sum(1 for m in metrics if m["extra_switches"] > 0),
        "rest_ms_min": round(min(rests), 1) if rests else None,
        "rest_ms_max": round(max(rests), 1) if rests else None,
        "min_port_pressure_bar": round(min(ports), 2) if ports else None,
        "groups": out_groups,
        "failed": {m["case"]: m["fail_reasons"] for m in metrics if not m["passed"]},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--cases", default="", help="only cases whose name contains this")
    ap.add_argument("--out", type=Path, default=None, help="also write the suite report here")
    args = ap.parse_args(argv)
    cases = [c for c in load_suite(SYNTHETIC).cases if args.cases in c.name]
    if not cases:
        print(f"suite: expected cases matching {args.cases!r}, but got none", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    results = run_cases(cases, workers=args.workers, path=str(SYNTHETIC), progress=False)
    wall = time.perf_counter() - t0
    if args.out is not None:
        from hil.suite.cli import suite_provenance
        from hil.suite.report import write_report

        cmd = ["python", "bench/suite.py", *(sys.argv[1:] if argv is None else argv)]
        write_report(args.out, results, title="Suite 'synthetic'",
                     provenance=suite_provenance(SYNTHETIC, "", cmd))
    out = summary([m for m, _ in results])
    out["workers"] = args.workers
    out["wall_s"] = round(wall, 1)
    print(f"synthetic suite: {out['passed']}/{out['total']} pass, "
          f"{out['extra_switch_cases']} cases with extra switches, {wall:.0f} s wall",
          file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
