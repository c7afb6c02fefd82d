"""Suite cases in lockstep with the project's own protocol and with the real-drive protocols.

    .venv/bin/python tests/drives/compare.py                 # the 4-case subset
    .venv/bin/python tests/drives/compare.py --all -j 2      # the whole synthetic suite
    .venv/bin/python tests/drives/compare.py --json out.json

For every case: own inverter + own valve driver (reference) against the CiA 402 inverter +
the DBC-mapped example valve driver, both over the same lockstep path (direct calls).
Prints the quadrant sequences, pass/fail and the differences of the numeric metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness as H  # noqa: E402

#: Q1..Q4 all switched: Q1->Q4 with rest, Q3->Q2 with rest, Q2->Q3, force reversal Q1->Q2
SUBSET = ("vr_F-30kN_v+100", "vr_F+15kN_v-50", "vr_F+30kN_v+100", "fr_Q1-Q2_v+50_dF2")
METRICS = ("peak_velocity_deviation_mm_s", "rms_velocity_deviation_mm_s",
           "late_velocity_deviation_mm_s", "settling_time_s", "rest_s",
           "min_abs_pressure_bar", "peak_pressure_bar", "energy_electric_J",
           "energy_loss_J")
VARIANT = ("cia402", H.MAPPED)


def compare_case(name: str) -> dict[str, Any]:
    from hil.suite.cases import load_suite

    case = load_suite().case(name)
    ref, _ = H.run_case(case)
    new, _ = H.run_case(case, *VARIANT)
    diff = {}
    for k in METRICS:
        a, b = ref[k], new[k]
        diff[k] = None if a is None or b is None else round(b - a, 4)
    return {"case": name, "expected": ref["expected_sequence"], "own": ref["sequence"],
            "drives": new["sequence"], "own_passed": ref["passed"],
            "drives_passed": new["passed"], "diff": diff,
            "own_metrics": {k: ref[k] for k in METRICS},
            "drives_metrics": {k: new[k] for k in METRICS}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="every case of the synthetic suite")
    ap.add_argument("-j", type=int, default=1, help="worker processes")
    ap.add_argument("--json", type=Path, help="write the comparison here")
    args = ap.parse_args(argv)
    from hil.suite.cases import load_suite

    names = [c.name for c in load_suite().cases] if args.all else list(SUBSET)
    if args.j > 1:
        with ProcessPoolExecutor(args.j) as pool:
            rows = list(pool.map(compare_case, names))
    else:
        rows = [compare_case(n) for n in names]
    same = sum(r["own"] == r["drives"] for r in rows)
    worst = {k: max((abs(r["diff"][k]) for r in rows if r["diff"][k] is not None),
                    default=0.0) for k in METRICS}
    for r in rows:
        print(f"{r['case']:<26} own {'-'.join(r['own']):<12} drives {'-'.join(r['drives']):<12} "
              f"passed {r['own_passed']}/{r['drives_passed']}  "
              f"d_peak {r['diff']['peak_velocity_deviation_mm_s']} mm/s  "
              f"d_E_el {r['diff']['energy_electric_J']} J")
    n_own = sum(r["own_passed"] for r in rows)
    n_drv = sum(r["drives_passed"] for r in rows)
    print(f"same quadrant sequence: {same}/{len(rows)}; passed own {n_own}, drives {n_drv}")
    print("largest |difference| per metric: " + ", ".join(f"{k} {v:g}" for k, v in worst.items()))
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "worst": worst}, indent=1) + "\n")
    return 0 if same == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
