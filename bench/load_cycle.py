"""Bench: the 1.8 t dig-and-dump arm cycle on the reference rig, and the efficiency map.

    python bench/load_cycle.py [--workers N] [--scheduler ADDRESS]

Runs the 55 s cycle in the closed loop (controller with its outer position loop) and the
quasi-stationary efficiency map per quadrant, and prints one JSON object on its last line:
``rmse_mm`` (goal <= 10), ``itae`` [m*s^2], ``delay_ms`` (velocity request of the EHA to rod
velocity by cross-correlation; goal <= 60), ``eff_peak_pct``
{Q1..Q4} (goal >= 70 in Q1, Q3, Q4) and the cycle's eta1, eta2 and DR. If the closed loop
cannot be imported, the cycle runs open-loop instead and stderr says so.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, help="local processes for the map (default: cores)")
    ap.add_argument("--scheduler", help="Dask scheduler address for the map")
    args = ap.parse_args(argv)
    from hil.cycles.effmap import (
        REFERENCE_FORCES,
        REFERENCE_SPEEDS,
        map_cases,
        peak_efficiency,
        run_point,
    )
    from hil.cycles.loader import load_builtin
    from hil.cycles.runner import closed_loop_available, evaluate, run_cycle
    from hil.cycles.scaling import REFERENCE_SCALING, to_rig
    from hil.harness.sweep import sweep
    from hil.plant.params import load_rig

    rig = load_rig()
    sc = to_rig(load_builtin("1.8t_dig_dump_arm"), rig, REFERENCE_SCALING)
    why = closed_loop_available()
    mode = "closed" if not why else "open"
    if why:
        print(f"closed loop missing ({why}): the cycle runs open-loop, without position "
              "feedback; rmse_mm, itae and delay_ms then describe the valve sequencing only",
              file=sys.stderr)
    ctl = None
    if mode == "closed":
        from eha_ctrl.params import load_params

        ctl = load_params()
    t0 = time.perf_counter()
    run = run_cycle(sc, rig, mode=mode, p_acc0=3.0e5, seed=0, controller_params=ctl)
    wall_cycle = time.perf_counter() - t0
    if run.error:
        print(f"cycle stopped early: {run.error}", file=sys.stderr)
    m = evaluate(run, rig, max_lag=0.5)
    print(f"cycle ({mode} loop): {sc.duration:.0f} s simulated in {wall_cycle:.1f} s; "
          f"RMSE {m.rmse_mm:.2f} mm, delay {m.delay_ms:.0f} ms", file=sys.stderr)
    t0 = time.perf_counter()
    cases = map_cases(speeds=REFERENCE_SPEEDS, forces=REFERENCE_FORCES,
                      quadrants=("Q1", "Q2", "Q3", "Q4"), rig=rig, driver=mode,
                      controller_params=ctl)
    res = sweep(run_point, cases, scheduler=args.scheduler, workers=args.workers,
                progress=sys.stderr.isatty(), desc="efficiency map")
    peak = peak_efficiency(res)
    print(f"efficiency map: {len(res)} points in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    e = m.energies.as_dict()
    out = {
        "mode": mode,
        "rmse_mm": round(m.rmse_mm, 3),
        "itae": round(m.itae, 4),
        "delay_ms": round(m.delay_ms, 1),
        "delay_speed_ms": round(m.delay_speed_ms, 1),
        "delay_reference_ms": round(m.delay_reference_ms, 1),
        "eff_peak_pct": {q: (None if math.isnan(p) else p) for q, p in peak.items()},
        "cycle_eta1_pct": round(100 * e["eta1"], 1),
        "cycle_eta2_pct": round(100 * e["eta2"], 1),
        "cycle_dr": round(e["dr"], 3),
        "peak_power_kW": round(m.peak_power / 1e3, 2),
        "events": len(run.events),
        "holds": sum(1 for e in run.events if getattr(e, "kind", "") == "hold"),
        "wall_cycle_s": round(wall_cycle, 1),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
