"""Plant speed and accuracy: the 20 s open-loop bench scenario at a 1 ms command period.

Runs the compiled plant (whole-profile loop, best of three, and one Python call per
period, as closed-loop use does), then the same hybrid model (same right-hand side and
analytic Jacobian, same device firmware at the same slots) with scipy's Radau at a tight
tolerance as the reference, and with scipy's BDF (``solve_ivp(method="BDF")``) as the
general-purpose stiff solver to compare speed with, side by side in the same run. Prints
per-channel NRMSE [% of the channel's range] against the reference, for the plant and for
BDF, the energy balance over the cycle and the integrator's work per period. Last line: a
JSON object.

    .venv/bin/python bench/plant.py [--duration 20] [--rtol 1e-9] [--bdf-rtol 1e-5]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from hil.plant import L, Plant
from hil.plant.integrator import N_REFRESH, N_SPLIT
from hil.plant.params import load_rig
from hil.plant.period import advance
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


def nrmse_pct(ref: dict[str, np.ndarray], sim: dict[str, np.ndarray]) -> dict[str, float]:
    """Per-channel RMS error [% of the reference channel's range]."""
    out = {}
    for name, (kind, idx) in CHANNELS.items():
        r = ref[kind][:, idx]
        s = sim[kind][:, idx]
        span = float(r.max() - r.min())
        out[name] = round(100.0 * float(np.sqrt(np.mean((s - r) ** 2))) / span, 5)
    return out


def energy_balance_pct(plant: Plant, e0: float) -> float:
    """(inputs - losses - change of stored energy) [% of the energy passed]."""
    e = plant.energies()
    inputs = e["shaft"] + e["supply"]
    losses = sum(plant.energy[i] for i in L.LOSS_SLOTS)
    stored = plant.stored_energy() - e0
    through = sum(abs(plant.energy[i]) for i in L.LOSS_SLOTS) + abs(e["shaft"]) + abs(e["supply"])
    return 100.0 * float(inputs - losses - stored) / float(through)


def work_per_period(plant: Plant, cmds: np.ndarray) -> dict[str, float]:
    """Newton iterations, Jacobian refreshes and split steps per period over the profile."""
    flags = plant._work[2 * L.NY + 2]
    r0, s0 = flags[N_REFRESH], flags[N_SPLIT]
    its = 0
    for k in range(cmds.shape[0]):
        its += advance(plant.y, plant.aux, plant.energy, cmds[k], plant.params, plant.period,
                       plant.rng, plant.meas, plant.alg, plant._work)
    n = cmds.shape[0]
    return {"newton_iterations": round(its / n, 3),
            "jacobian_refreshes": round(float(flags[N_REFRESH] - r0) / n, 4),
            "split_steps": round(float(flags[N_SPLIT] - s0) / n, 5)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--rtol", type=float, default=1e-9, help="reference Radau rtol")
    ap.add_argument("--bdf-rtol", type=float, default=1e-5,
                    help="rtol of the scipy BDF run the speed is compared with")
    args = ap.parse_args()
    rig = load_rig()
    cmds, ic = bench_profile(rig, args.duration)
    n = cmds.shape[0]
    Plant(rig, initial=ic).run(cmds[:10])  # compile (cached on disk after the first run)
    Plant(rig, initial=ic).step(cmds[0])

    best_run = np.inf
    for _ in range(3):
        plant = Plant(rig, initial=ic)
        e0 = plant.stored_energy()
        t0 = time.perf_counter()
        trace = plant.run(cmds)
        best_run = min(best_run, time.perf_counter() - t0)
    balance = energy_balance_pct(plant, e0)
    plant = Plant(rig, initial=ic)
    t0 = time.perf_counter()
    for k in range(n):
        plant.step(cmds[k])
    wall_step = time.perf_counter() - t0
    sim_s = n * plant.period
    work = work_per_period(Plant(rig, initial=ic), cmds)

    print(f"scipy BDF rtol={args.bdf_rtol:g} over {sim_s:g} s ...", file=sys.stderr)
    t0 = time.perf_counter()
    ys_bdf, algs_bdf = reference_run(rig, ic, cmds, rtol=args.bdf_rtol, method="BDF")
    wall_bdf = time.perf_counter() - t0
    print(f"reference: Radau rtol={args.rtol:g} over {sim_s:g} s ...", file=sys.stderr)
    t0 = time.perf_counter()
    ys, algs = reference_run(rig, ic, cmds, rtol=args.rtol)
    wall_ref = time.perf_counter() - t0
    ref = {"alg": algs, "y": ys}
    nrmse = nrmse_pct(ref, {"alg": trace.alg, "y": trace.y})
    nrmse_bdf = nrmse_pct(ref, {"alg": algs_bdf, "y": ys_bdf})
    for name in CHANNELS:
        print(f"  {name:12s} NRMSE {nrmse[name]:.5f} %  (scipy BDF {nrmse_bdf[name]:.5f} %)",
              file=sys.stderr)
    print(f"  energy balance {balance:+.4f} % of the energy passed; per period: "
          f"{work['newton_iterations']} Newton iterations, {work['jacobian_refreshes']} "
          f"Jacobian refreshes, {work['split_steps']} split steps", file=sys.stderr)
    print(f"  plant {best_run:.3f} s, scipy BDF {wall_bdf:.1f} s: "
          f"{wall_bdf / best_run:.0f}x", file=sys.stderr)
    result = {
        "realtime_factor": round(sim_s / best_run, 1),
        "realtime_factor_step_api": round(sim_s / wall_step, 1),
        "steps_per_s": round(n / best_run),
        "nrmse_pct": nrmse,
        "nrmse_worst_pct": max(nrmse.values()),
        "energy_balance_pct": round(balance, 5),
        "speedup_vs_scipy_bdf": round(wall_bdf / best_run, 1),
        "scipy_bdf_wall_s": round(wall_bdf, 1),
        "scipy_bdf_rtol": args.bdf_rtol,
        "scipy_bdf_nrmse_worst_pct": max(nrmse_bdf.values()),
        "work_per_period": work,
        "reference_wall_s": round(wall_ref, 1),
        "simulated_s": sim_s,
        "period_s": plant.period,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
