"""Real-time factor of controller + simulated rig in one process (1 kHz control period).

    .venv/bin/python bench/closed_loop.py

Runs three suite cases (velocity reversal with rest, force reversals) after a warm-up of
the compiled plant. realtime_factor = simulated time / CPU time of this process (robust
against other load on the machine); realtime_factor_wall = simulated time / wall time.
A second, instrumented run of the same cases splits a period's CPU time into the
controller step, the plant step (compiled code and its call) and the rest (the harness:
sensor record, request, command and result arrays, the cases' profiles); the clock reads
of the split cost about 0.1 us each. The last line is JSON.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eha_ctrl.controller import Controller  # noqa: E402
from hil.harness.closed_loop import run  # noqa: E402
from hil.plant import Plant  # noqa: E402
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
    split = _split(cases)
    out = {"simulated_s": round(sim, 3), "cpu_s": round(cpu, 3), "wall_s": round(wall, 3),
           "realtime_factor": round(sim / cpu, 2), "realtime_factor_wall": round(sim / wall, 2),
           **split, "load_average_1min": round(load, 2), "goal": 30.0}
    print(f"controller + plant: {sim:.2f} s simulated in {cpu:.2f} s CPU ({wall:.2f} s wall, "
          f"load {load:.1f}) = {out['realtime_factor']}x real time "
          f"({out['realtime_factor_wall']}x by wall clock); a period: controller "
          f"{split['controller_us']} us, plant {split['plant_us']} us, harness "
          f"{split['harness_us']} us of {split['period_cpu_us']} us CPU")
    print(json.dumps(out))
    return 0


def _split(cases: list) -> dict[str, float]:
    """CPU time per period [us] of the controller step, the plant step and the rest."""
    clock = time.thread_time_ns
    spent = {"controller": 0, "plant": 0}
    ctl_step, plant_step = Controller.step, Plant.step

    def timed_ctl(self, *a):
        t0 = clock()
        r = ctl_step(self, *a)
        spent["controller"] += clock() - t0
        return r

    def timed_plant(self, *a):
        t0 = clock()
        r = plant_step(self, *a)
        spent["plant"] += clock() - t0
        return r

    Controller.step, Plant.step = timed_ctl, timed_plant
    try:
        n = 0
        t0 = clock()
        for c in cases:
            n += len(run(c.velocity, c.force, c.duration, x0=c.spec.x0).t)
        total = clock() - t0
    finally:
        Controller.step, Plant.step = ctl_step, plant_step
    us = {k: v / n / 1e3 for k, v in spent.items()}
    return {"period_cpu_us": round(total / n / 1e3, 1),
            "controller_us": round(us["controller"], 1),
            "plant_us": round(us["plant"], 1),
            "harness_us": round(total / n / 1e3 - us["controller"] - us["plant"], 1)}


if __name__ == "__main__":
    sys.exit(main())
