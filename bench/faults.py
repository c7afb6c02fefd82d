"""The fault matrix: every fault, its detection, the load held, pressures, return to service.

    .venv/bin/python bench/faults.py [--processes 2] [--only NAME ...]

Prints the matrix as a Markdown table, then one JSON line (the last line) with
``faults_total``, ``faults_held``, ``max_drift_mm`` (over the faults held), ``max_detect_periods``,
``spoof_rejected_pct`` and the documented gaps.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hil.faults.matrix import markdown, run_all  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="scenario names (default: all)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    figs = run_all(args.only or None, processes=args.processes)
    print(markdown(figs))
    print()
    held = [f for f in figs if f.held]
    spoofs = [f for f in figs if f.spoof_sent]
    sent = sum(f.spoof_sent for f in spoofs)
    applied = sum(f.spoof_applied for f in spoofs)
    base = sum(f.spoof_base_accepted for f in spoofs)
    for f in figs:
        if f.gap and not f.passed:
            print(f"- gap, {f.name}: {f.gap}")
    out = {
        "faults_total": len(figs),
        "faults_held": len(held),
        "faults_passed": sum(f.passed for f in figs),
        "max_drift_mm": round(max((f.drift_mm for f in held), default=float("nan")), 4),
        "max_detect_periods": max((f.detect_periods for f in held
                                   if f.detect_periods is not None and f.budget == 1),
                                  default=None),
        "kill_timeout_periods": next((f.detect_periods for f in figs
                                      if f.name == "controller_killed"), None),
        "max_p_bar": round(max(f.p_max_bar for f in figs), 1),
        "spoof_sent": sent,
        "spoof_rejected_pct": round(100.0 * (1 - applied / sent), 3) if sent else None,
        "spoof_plain_e2e_accepted_pct": round(100.0 * base / sent, 2) if sent else None,
        "gaps": sorted(f.name for f in figs if f.gap and not f.passed),
        "failed": sorted(f.name for f in figs if not f.passed and not f.gap),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(out))
    return 0 if not out["failed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
