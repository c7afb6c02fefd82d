"""Plant speed and accuracy: the 20 s open-loop bench scenario at a 1 ms command period.

Runs the compiled plant twice (whole-profile loop and one Python call per
period, as closed-loop use does), then the same model with scipy's Radau at a
tight tolerance as the reference, and prints per-channel NRMSE [% of the
channel's range]. Last line: a JSON object.

    .venv/bin/python bench/plant.py [--duration 20] [--rtol 1e-9]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from hil.plant import L, Plant
from hil.plant.params import load_rig
from hil.plant.reference import reference_run
from hil.plant.scenarios import bench_profile

CHANNELS = {
    "p_pist": ("alg", L.A_P_PIST),
    "p_rod": ("alg", L.A_P_ROD),
    "p_A": ("alg", L.A_P_A),
    "p_B": ("alg", L.A_P_B),
    "p_acc": ("alg", L.A_P_LP),
    "position": ("y", L.X),
    "velocity": ("y", L.V),
    "motor_speed": ("y", L.OMEGA),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--rtol", type=float, default=1e-9, help="reference Radau rtol")
    args = ap.parse_args()
    rig = load_rig()
    cmds, ic = bench_profile(rig, args.duration)
    n = cmds.shape[0]
    Plant(rig, initial=ic).run(cmds[:10])  # compile (cached on disk after the first run)
    Plant(rig, initial=ic).step(cmds[0])

    best_run = np.inf
    for _ in range(3):
        plant = Plant(rig, initial=ic)
        t0 = time.perf_counter()
        trace = plant.run(cmds)
        best_run = min(best_run, time.perf_counter() - t0)
    plant = Plant(rig, initial=ic)
    t0 = time.perf_counter()
    for k in range(n):
        plant.step(cmds[k])
    wall_step = time.perf_counter() - t0
    sim_s = n * plant.period

    print(f"reference: Radau rtol={args.rtol:g} over {sim_s:g} s ...", file=sys.stderr)
    t0 = time.perf_counter()
    ys, algs = reference_run(rig, ic, cmds, rtol=args.rtol)
    wall_ref = time.perf_counter() - t0
    ref = {"alg": algs, "y": ys}
    sim = {"alg": trace.alg, "y": trace.y}
    nrmse = {}
    for name, (kind, idx) in CHANNELS.items():
        r = ref[kind][:, idx]
        s = sim[kind][:, idx]
        span = float(r.max() - r.min())
        nrmse[name] = round(100.0 * float(np.sqrt(np.mean((s - r) ** 2))) / span, 5)
        print(f"  {name:12s} NRMSE {nrmse[name]:.5f} %  (range {span:.4g})", file=sys.stderr)
    result = {
        "realtime_factor": round(sim_s / best_run, 1),
        "realtime_factor_step_api": round(sim_s / wall_step, 1),
        "steps_per_s": round(n / best_run),
        "nrmse_pct": nrmse,
        "reference_wall_s": round(wall_ref, 1),
        "simulated_s": sim_s,
        "period_s": plant.period,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
