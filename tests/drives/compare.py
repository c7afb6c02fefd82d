"""Suite cases in lockstep with the project's own protocol and with the real-drive protocols.

    .venv/bin/python tests/drives/compare.py                 # the 4-case subset
    .venv/bin/python tests/drives/compare.py --all -j 2      # the whole synthetic suite
    .venv/bin/python tests/drives/compare.py --json out.json

For every case: own inverter + own valve driver (reference) against the CiA 402 inverter +
the DBC-mapped example valve driver, both over the same lockstep path (direct calls).
Prints the quadrant sequences, pass/fail and the differences of the numeric metrics.

Over buses, metrics from the recordings (``replay --bus``), one JSON line per case as it
finishes (a run cut short keeps what it did):

    compare.py --run direct --jsonl own.jsonl                          # own protocol
    compare.py --run socketcan:vcan0 --drive-bus socketcan:vcan1 --valve-bus \
        socketcan:vcan2 --drives --jsonl drives.jsonl --out DIR         # in the vcan VM
    compare.py --against own.jsonl drives.jsonl                        # the comparison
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


def run_jsonl(args: argparse.Namespace) -> int:
    """Run the cases over ``args.run`` one by one, appending a JSON line per case."""
    import time

    from hil.harness.direct import DriveSetup
    from hil.suite.cases import load_suite
    from hil.suite.runner import run_cases_over_bus

    drives = DriveSetup("cia402", "mapped") if args.drives else DriveSetup()
    done = set()
    if args.jsonl.exists():
        done = {json.loads(ln)["case"] for ln in args.jsonl.read_text().splitlines() if ln}
    suite = load_suite()
    names = args.cases.split(",") if args.cases else [c.name for c in suite.cases]
    cases = [suite.case(n) for n in names if n not in done]  # in the order given
    out = args.out or args.jsonl.with_suffix("")
    for c in cases:
        t0 = time.monotonic()
        (m, _), = run_cases_over_bus([c], args.run, out, progress=False, drives=drives,
                                     drive_bus=args.drive_bus, valve_bus=args.valve_bus)
        m = {**m, "wall_s": round(time.monotonic() - t0, 1)}
        with args.jsonl.open("a") as f:
            f.write(json.dumps(m, default=float) + "\n")
        print(f"{c.name}: {'-'.join(m['sequence'])} passed {m['passed']} "
              f"({m['wall_s']} s)", flush=True)
    return 0


def against(a_path: Path, b_path: Path) -> int:
    """Compare two JSON-lines files of per-case metrics (reference first)."""
    def rows(p: Path) -> dict[str, dict[str, Any]]:
        return {r["case"]: r for r in map(json.loads, p.read_text().splitlines()) if r}

    a, b = rows(a_path), rows(b_path)
    names = [n for n in a if n in b]
    same = [n for n in names if a[n]["sequence"] == b[n]["sequence"]]
    verdict = [n for n in names if a[n]["passed"] == b[n]["passed"]]
    worst: dict[str, tuple[float, str]] = {}
    for k in METRICS:
        for n in names:
            x, y = a[n][k], b[n][k]
            if x is None or y is None:
                continue
            d = abs(y - x)
            if k not in worst or d > worst[k][0]:
                worst[k] = (round(d, 4), n)
    rel_el = max((abs(b[n]["energy_electric_J"] - a[n]["energy_electric_J"])
                  / max(1.0, abs(a[n]["energy_electric_J"])) for n in names), default=0.0)
    summary = {"cases": len(names), "same_sequence": len(same), "same_verdict": len(verdict),
               "passed_ref": sum(a[n]["passed"] for n in names),
               "passed_other": sum(b[n]["passed"] for n in names),
               "worst": {k: {"diff": v[0], "case": v[1]} for k, v in worst.items()},
               "worst_energy_electric_rel": round(rel_el, 4),
               "wall_s_other": round(sum(b[n].get("wall_s", 0.0) for n in names), 1)}
    for n in names:
        if n not in same or n not in verdict:
            print(f"{n}: {a[n]['sequence']} / {b[n]['sequence']}, passed "
                  f"{a[n]['passed']} / {b[n]['passed']}")
    print(json.dumps(summary))
    return 0 if len(same) == len(verdict) == len(names) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="every case of the synthetic suite")
    ap.add_argument("-j", type=int, default=1, help="worker processes")
    ap.add_argument("--json", type=Path, help="write the comparison here")
    ap.add_argument("--run", metavar="BUS", help="run over BUS (or 'direct'), see module doc")
    ap.add_argument("--drive-bus")
    ap.add_argument("--valve-bus")
    ap.add_argument("--drives", action="store_true", help="--run: CiA 402 + mapped valves")
    ap.add_argument("--cases", default="", help="--run: only these (comma-separated)")
    ap.add_argument("--jsonl", type=Path, help="--run: append the per-case metrics here")
    ap.add_argument("--out", type=Path, help="--run: recordings folder")
    ap.add_argument("--against", nargs=2, type=Path, metavar=("REF", "OTHER"))
    args = ap.parse_args(argv)
    if args.against:
        return against(*args.against)
    if args.run:
        if args.jsonl is None:
            ap.error("--run needs --jsonl")
        return run_jsonl(args)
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
