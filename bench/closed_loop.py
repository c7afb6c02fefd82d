"""Real-time factor of controller + simulated rig in one process (1 kHz control period).

    .venv/bin/python bench/closed_loop.py

Runs three suite cases (velocity reversal with rest, force reversals) after a warm-up of
the compiled plant. realtime_factor = simulated time / CPU time of this process (robust
against other load on the machine); realtime_factor_wall = simulated time / wall time.
The last line is JSON.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil.harness.closed_loop import run  # noqa: E402
from hil.suite.cases import load_suite  # noqa: E402

CASES = ("vr_F-30kN_v+100", "fr_Q2-Q1_v+100_dF5", "fr_Q3-Q4_v-150_dF5")


def main() -> int:
    suite = load_suite()
    cases = [suite.case(n) for n in CASES]
    run(cases[0].velocity, cases[0].force, 0.2, x0=cases[0].spec.x0)  # compile / warm up
    sim = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    for c in cases:
        res = run(c.velocity, c.force, c.duration, x0=c.spec.x0)
        sim += float(res.t[-1])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    out = {"simulated_s": round(sim, 3), "cpu_s": round(cpu, 3), "wall_s": round(wall, 3),
           "realtime_factor": round(sim / cpu, 2), "realtime_factor_wall": round(sim / wall, 2),
           "load_average_1min": round(load, 2), "goal": 10.0}
    print(f"controller + plant: {sim:.2f} s simulated in {cpu:.2f} s CPU ({wall:.2f} s wall, "
          f"load {load:.1f}) = {out['realtime_factor']}x real time "
          f"({out['realtime_factor_wall']}x by wall clock)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
