"""CPU time of the composed controller step (p50/p99), on recorded closed-loop inputs.

    .venv/bin/python bench/controller.py [--repeat 3]

The inputs are the sensor records of two closed-loop runs of the synthetic suite (a
velocity reversal with a rest and a force reversal through Q2 -> Q1), so every block and
the switch chains are exercised. On a shared machine the tail is other load: the p99 of
each repeat and the p99 of the steps during which the thread was not preempted
(involuntary context switches, getrusage) are reported besides. The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eha_ctrl.controller import Controller  # noqa: E402
from eha_ctrl.types import Request  # noqa: E402
from hil.harness.closed_loop import run, sensors_of  # noqa: E402
from hil.suite.cases import load_suite  # noqa: E402

CASES = ("vr_F-30kN_v+100", "fr_Q2-Q1_v+100_dF5")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    suite = load_suite()
    records = []
    for name in CASES:
        c = suite.case(name)
        res = run(c.velocity, c.force, c.duration, x0=c.spec.x0)
        pairs = zip(res.meas, res.v_case, strict=True)
        records.append([(sensors_of(m), Request(float(v))) for m, v in pairs])
    ctl = Controller()
    samples: list[int] = []
    quiet: list[int] = []  # steps during which this thread was not preempted
    per_repeat: list[float] = []
    clock = time.thread_time_ns
    usage = getattr(resource, "RUSAGE_THREAD", resource.RUSAGE_SELF)
    for _ in range(args.repeat):
        rep: list[int] = []
        for rec in records:
            st = ctl.initial_state()
            for sens, req in rec:
                c0 = resource.getrusage(usage).ru_nivcsw
                t0 = clock()
                st, _, _, _ = ctl.step(st, sens, req)
                dt = clock() - t0
                rep.append(dt)
                if resource.getrusage(usage).ru_nivcsw == c0:
                    quiet.append(dt)
        rep.sort()
        per_repeat.append(round(rep[int(len(rep) * 0.99)] / 1e3, 2))
        samples.extend(rep)
    samples.sort()
    quiet.sort()
    n = len(samples)
    out = {
        "steps": n,
        "p50_us": round(samples[n // 2] / 1e3, 2),
        "p99_us": round(samples[int(n * 0.99)] / 1e3, 2),
        "max_us": round(samples[-1] / 1e3, 2),
        "mean_us": round(statistics.fmean(samples) / 1e3, 2),
        "p99_us_per_repeat": per_repeat,
        "steps_not_preempted": len(quiet),
        "p99_us_not_preempted": round(quiet[int(len(quiet) * 0.99)] / 1e3, 2) if quiet else None,
        "goal_p99_us": 50.0,
        "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
    }
    print(f"composed controller step over {n} periods (thread CPU time): p50 {out['p50_us']} "
          f"us, p99 {out['p99_us']} us (per repeat {per_repeat}), max {out['max_us']} us; "
          f"p99 of the {len(quiet)} steps not preempted {out['p99_us_not_preempted']} us; "
          f"load average {out['load_average_1min']}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
