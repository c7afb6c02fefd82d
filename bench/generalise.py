"""The controller off its tuning grid: the randomised suite on the evaluation seeds.

    .venv/bin/python bench/generalise.py [--n 200] [--seeds 1001,1002,1003] [--workers 2]
                                         [--no-spread] [--out DIR]

Draws ``n`` cases per seed (``hil.suite.random_suite``: velocity and force reversals,
velocities, forces, force steps and start positions anywhere in range) and runs them
in-process twice: on the nominal rig, and with a rig variant per case (``--rig-spread``:
leakage, bulk modulus, friction, mass, valve and speed-loop dynamics, precharge as
``hil.suite.spread`` spreads them). The default seeds are the evaluation seeds
(``EVALUATION_SEEDS``), which no tuning uses. Last stdout line, a JSON object:

* ``random_pass_pct``, ``random_spread_pass_pct``: cases passing every check of the suite
  [%], nominal rig and rig spread;
* ``extra_switch_cases``: cases with a quadrant switch beyond the expected sequence
  (``nominal``, ``spread``);
* ``worst_force_reversal_peak_mm_s``: the largest peak velocity deviation of a force
  reversal with 0 < dF <= 5 kN (the cases judged on their peak), per rig set;
* ``hold_cases``: cases that went to HOLD, with the event that names the cause and
  whether the request needed more oil than the accumulator held (``beyond_accumulator``,
  the oil needed and held [L], from the rig variant alone);
* ``failed``: per rig set, each failing case with its reasons (and variant);
* ``seeds``, ``n``, ``wall_s``, ``load_avg_1min``.

Exit status 0 (the figures are the result). ``--out DIR`` keeps each run's report.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eha_ctrl.paramfile import write_atomic  # noqa: E402
from hil.suite.cases import load_suite  # noqa: E402
from hil.suite.random_suite import EVALUATION_SEEDS, draw_suite  # noqa: E402
from hil.suite.report import write_report  # noqa: E402
from hil.suite.runner import run_cases  # noqa: E402


def _run(seed: int, n: int, spread: bool, workers: int, out: Path | None
         ) -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "suite.toml"
        write_atomic(path, draw_suite(seed, n, rig_spread=spread))
        suite = load_suite(path)
        results = run_cases(suite.cases, workers=workers, path=str(path), progress=False)
        if out is not None:
            d = out / f"seed{seed}{'_spread' if spread else ''}"
            write_report(d, results, title=f"Random suite, seed {seed}"
                         + (", rig spread" if spread else ""))
            write_atomic(d / "suite.toml", path.read_text())
    return [m for m, _ in results]


def _figures(ms: list[dict[str, Any]]) -> dict[str, Any]:
    small = [m["peak_velocity_deviation_mm_s"] for m in ms
             if m["kind"] == "force_reversal" and 0.0 < m["df_kN"] <= 5.0
             and m["peak_velocity_deviation_mm_s"] is not None]
    holds = []
    for m in ms:
        if not m["checks"].get("no_hold", True):
            holds.append({"case": m["case"], "event": m.get("hold_cause"),
                          "rig_variant": m.get("rig_variant"),
                          "beyond_accumulator": m.get("beyond_accumulator"),
                          "accumulator_oil_needed_l": m.get("accumulator_oil_needed_l"),
                          "accumulator_oil_held_l": m.get("accumulator_oil_held_l")})
    return {
        "pass_pct": round(100.0 * sum(bool(m["passed"]) for m in ms) / len(ms), 2),
        "passed": sum(bool(m["passed"]) for m in ms), "total": len(ms),
        "extra_switch_cases": sum(1 for m in ms if m["extra_switches"]),
        "worst_force_reversal_peak_mm_s": round(max(small), 1) if small else None,
        "hold_cases": holds,
        "failed": [{"case": m["case"], "reasons": m["fail_reasons"],
                    "rig_variant": m.get("rig_variant")} for m in ms if not m["passed"]],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="cases per seed")
    ap.add_argument("--seeds", default=",".join(map(str, EVALUATION_SEEDS)),
                    help="comma-separated seeds (default: the evaluation seeds)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-spread", action="store_true", help="only the nominal rig")
    ap.add_argument("--out", type=Path, help="keep each run's report here")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    t0 = time.perf_counter()
    sets = {"nominal": False} if args.no_spread else {"nominal": False, "spread": True}
    figs = {}
    for name, spread in sets.items():
        ms = [m for s in seeds for m in _run(s, args.n, spread, args.workers, args.out)]
        figs[name] = _figures(ms)
        f = figs[name]
        print(f"{name}: {f['passed']}/{f['total']} pass ({f['pass_pct']} %), "
              f"{f['extra_switch_cases']} cases with extra switches, worst force-reversal "
              f"peak {f['worst_force_reversal_peak_mm_s']} mm/s, {len(f['hold_cases'])} HOLD")
    result: dict[str, Any] = {
        "random_pass_pct": figs["nominal"]["pass_pct"],
        "random_spread_pass_pct": figs["spread"]["pass_pct"] if "spread" in figs else None,
        "extra_switch_cases": {k: v["extra_switch_cases"] for k, v in figs.items()},
        "worst_force_reversal_peak_mm_s": {k: v["worst_force_reversal_peak_mm_s"]
                                           for k, v in figs.items()},
        "hold_cases": {k: v["hold_cases"] for k, v in figs.items()},
        "failed": {k: v["failed"] for k, v in figs.items()},
        "seeds": seeds, "n": args.n, "wall_s": round(time.perf_counter() - t0, 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
