"""Plant speed and accuracy: the 20 s open-loop bench scenario at a 1 ms command period.

Runs the compiled plant (whole-profile loop, best of three, and one Python call per
period, as closed-loop use does), then the same hybrid model (same right-hand side,
same device firmware once a device slot) with scipy's ``solve_ivp``: BDF at ``--bdf-rtol``
for the speed ratio, and Radau at a tight ``--rtol`` as the accuracy reference. Prints
the per-channel NRMSE [% of the channel's range] of the plant (and of BDF) against
Radau, and the plant's energy balance over the run: |inputs - losses - stored| as a
share of the energy that went through. Last line: a JSON object.

    .venv/bin/python bench/plant.py [--duration 20] [--rtol 1e-9] [--bdf-rtol 1e-6]
"""

from __future__ import annotations

import argparse
import json
import os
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


def nrmse(sim: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> dict[str, float]:
    """NRMSE [% of the reference channel's range] of every bench channel."""
    out = {}
    for name, (kind, idx) in CHANNELS.items():
        r = ref[kind][:, idx]
        s = sim[kind][:, idx]
        out[name] = round(100.0 * float(np.sqrt(np.mean((s - r) ** 2))) / float(np.ptp(r)), 5)
    return out


def energy_balance_pct(plant: Plant) -> float:
    """|shaft + supply - losses - stored| since the plant's start, % of the energy that went
    through."""
    e = plant.energies()
    inputs = e["shaft"] + e["supply"]
    losses = sum(plant.energy[i] for i in L.LOSS_SLOTS)
    stored = plant.stored_energy() - plant.energy0
    through = sum(abs(plant.energy[i]) for i in L.LOSS_SLOTS) + abs(e["shaft"]) + abs(e["supply"])
    return 100.0 * abs(inputs - losses - stored) / through


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--rtol", type=float, default=1e-9, help="reference Radau rtol")
    ap.add_argument("--bdf-rtol", type=float, default=1e-6, help="scipy BDF rtol (speed ratio)")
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
    balance = energy_balance_pct(plant)
    plant = Plant(rig, initial=ic)
    iters = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        plant.step(cmds[k])
        iters[k] = plant.last_newton_iterations
    wall_step = time.perf_counter() - t0
    sim_s = n * plant.period
    sim = {"alg": trace.alg, "y": trace.y}

    print(f"scipy BDF rtol={args.bdf_rtol:g} over {sim_s:g} s ...", file=sys.stderr)
    t0 = time.perf_counter()
    ys_bdf, algs_bdf = reference_run(rig, ic, cmds, rtol=args.bdf_rtol, method="BDF")
    wall_bdf = time.perf_counter() - t0
    print(f"reference: Radau rtol={args.rtol:g} over {sim_s:g} s ...", file=sys.stderr)
    t0 = time.perf_counter()
    ys, algs = reference_run(rig, ic, cmds, rtol=args.rtol)
    wall_ref = time.perf_counter() - t0
    ref = {"alg": algs, "y": ys}
    err = nrmse(sim, ref)
    err_bdf = nrmse({"alg": algs_bdf, "y": ys_bdf}, ref)
    for name in CHANNELS:
        print(f"  {name:12s} NRMSE {err[name]:.5f} %  (BDF {err_bdf[name]:.5f} %)", file=sys.stderr)
    print(f"  energy balance {balance:.4f} % of the energy through", file=sys.stderr)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    result = {
        "realtime_factor": round(sim_s / best_run, 1),
        "realtime_factor_step_api": round(sim_s / wall_step, 1),
        "speedup_vs_scipy_bdf": round(wall_bdf / best_run, 1),
        "steps_per_s": round(n / best_run),
        "newton_iterations_per_period": round(float(iters.mean()), 2),
        "nrmse_pct": err,
        "worst_nrmse_pct": max(err.values()),
        "bdf_worst_nrmse_pct": max(err_bdf.values()),
        "energy_balance_pct": round(balance, 4),
        "bdf_rtol": args.bdf_rtol,
        "bdf_wall_s": round(wall_bdf, 1),
        "reference_rtol": args.rtol,
        "reference_wall_s": round(wall_ref, 1),
        "simulated_s": sim_s,
        "period_s": plant.period,
        "load_average_1min": round(load, 2),
        "goal_realtime_factor": 150.0,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
