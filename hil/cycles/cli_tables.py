"""The table commands of the load-cycle analysis, ``main(argv) -> int`` each.

* :func:`grid_main` — eta2 and DR over the 25/50/75/100 % velocity x force grid (Table 4.2)
* :func:`energy_table_main` — energies, eta1, eta2, DR of the scaled 18 t cycles (Table 4.1)

Their cells run in worker processes (:func:`grid_case`, :func:`table_case`); outputs and
errors as in :mod:`hil.cycles.cli`.
"""

from __future__ import annotations

import math
from typing import Any

from hil.cycles.cli_common import (
    Parser,
    check_mode,
    check_parallel,
    common_options,
    cycle_options,
    floats,
    guard,
    parallel_options,
    resolve_cycle,
    rig_params,
    run_provenance,
    sweep_all,
    write_outputs,
)

__all__ = ["energy_table", "energy_table_main", "grid_case", "grid_main", "table_case"]

GRID_LEVELS = (0.25, 0.5, 0.75, 1.0)


def energy_table(rows: dict[str, Any]) -> str:
    """Markdown table in the layout of Table 4.1 (columns = runs, energies in kJ)."""
    keys = [("cyl_out", "E_cyl,out [kJ]"), ("cyl_in", "E_cyl,in [kJ]"),
            ("elec_in", "E_elec,in [kJ]"), ("elec_out", "E_elec,out [kJ]"),
            ("acc_in", "E_acc,in [kJ]"), ("acc_out", "E_acc,out [kJ]"),
            ("loss", "E_loss [kJ]")]
    head = "| | " + " | ".join(rows) + " |\n|---|" + "---|" * len(rows) + "\n"
    body = ""
    for k, label in keys:
        body += f"| {label} | " + " | ".join(f"{r[k] / 1e3:.3f}" for r in rows.values()) + " |\n"
    for k, label, fmt in (("eta1", "eta1", "{:.1%}"), ("eta2", "eta2", "{:.1%}"),
                          ("dr", "DR", "{:.3f}")):
        body += f"| {label} | " + " | ".join(
            "n/a" if not math.isfinite(r[k]) else fmt.format(r[k]) for r in rows.values()) + " |\n"
    return head + body


# ------------------------------------------------------------------ Table 4.2 grid
def grid_case(case: dict[str, Any]) -> dict[str, Any]:
    """One cell of the velocity x force grid (module level: runs in worker processes)."""
    from hil.cycles.runner import evaluate, run_cycle
    from hil.cycles.scaling import linear_scaled

    sc = linear_scaled(case["cycle"], case["v"], case["f"])
    run = run_cycle(sc, case["rig"], mode=case["mode"], p_acc0=case["p_acc0"], seed=0,
                    controller_params=case["controller"])
    if run.error:
        return {"v": case["v"], "f": case["f"], "error": run.error}
    m = evaluate(run, case["rig"], max_lag=0.5)
    e = m.energies.as_dict()
    return {"v": case["v"], "f": case["f"], "eta2": e["eta2"], "dr": e["dr"],
            "eta1": e["eta1"], "rmse_mm": m.rmse_mm, "energies_J": e, "error": ""}


def _grid(argv: list[str]) -> int:
    ap = Parser(prog="python -m hil grid", description=grid_main.__doc__)
    common_options(ap, "out/grid")
    cycle_options(ap)
    parallel_options(ap)
    ap.add_argument("--levels", help="comma-separated scale factors (default 0.25,0.5,0.75,1)")
    args = ap.parse_args(argv)
    check_parallel(args)
    rig = rig_params(args.rig)
    ctl = check_mode(args.mode)
    levels = floats("--levels", args.levels, GRID_LEVELS, 0.01, 1.0)
    sc = resolve_cycle(args.cycle, rig, args.scaling)
    from hil.cycles.plots import plot_grid
    from hil.harness.sweep import grid

    cases = [{**g, "cycle": sc, "rig": rig, "mode": args.mode, "p_acc0": args.p_acc0,
              "controller": ctl} for g in grid(v=levels, f=levels)]
    res = sweep_all(grid_case, cases, args, "grid", lambda r: f"grid cell v={r['v']}, F={r['f']}")
    cell = {(r["v"], r["f"]): r for r in res}

    def table(key: str, fmt: str) -> str:
        s = "| | " + " | ".join(f"{f:.0%} F" for f in levels) + " |\n|---|" + \
            "---|" * len(levels) + "\n"
        for v in levels:
            s += f"| {v:.0%} v | " + " | ".join(fmt.format(cell[(v, f)][key])
                                               for f in levels) + " |\n"
        return s

    md = (f"# Scaled cycle grid: {sc.name} ({args.mode} loop)\n\n## eta2 = 1 - E_loss / "
          f"(E_elec,in + E_acc,in + E_cyl,in)\n\n{table('eta2', '{:.1%}')}\n"
          f"## DR = E_loss / (|E_cyl,out| + E_cyl,in)\n\n{table('dr', '{:.3f}')}\n"
          f"## position RMSE [mm]\n\n{table('rmse_mm', '{:.2f}')}")
    fig = plot_grid(cell, levels, title=f"{sc.name}: linear scalings of velocity and load "
                                        f"({args.mode} loop)")
    data = {"cycle": sc.name, "mode": args.mode, "levels": list(levels),
            "cells": [{k: v for k, v in r.items() if k != "energies_J"} | {
                "energies_J": r["energies_J"]} for r in res]}
    write_outputs(args.out, "grid", md, data, fig,
                  run_provenance("python -m hil grid", argv, args))
    print(f"grid of {len(res)} runs of {sc.name}; wrote {args.out}/")
    return 0


def grid_main(argv: list[str]) -> int:
    """eta2 and DR of a cycle over a velocity x force scaling grid (Table 4.2)."""
    return guard("python -m hil grid", _grid, argv)


# ------------------------------------------------------------------ Table 4.1
def table_case(case: dict[str, Any]) -> dict[str, Any]:
    """One shipped 18 t cycle, scaled and run (module level: runs in worker processes)."""
    from hil.cycles.runner import evaluate, run_cycle

    sc = resolve_cycle(case["name"], case["rig"], "fit")
    run = run_cycle(sc, case["rig"], mode=case["mode"], p_acc0=case["p_acc0"], seed=0,
                    controller_params=case["controller"])
    if run.error:
        return {"name": case["name"], "error": run.error}
    m = evaluate(run, case["rig"], max_lag=0.5)
    holds = sum(1 for e in run.events if getattr(e, "kind", "") == "hold")
    return {"name": case["name"], "error": "", "holds": holds,
            "energies_J": m.energies.as_dict(),
            "energies_estimate_J": m.energies_estimate.as_dict(), "rmse_mm": m.rmse_mm,
            "duration_s": sc.duration, "load_scale": sc.load_scale,
            "velocity_scale": sc.velocity_scale, "time_scale": sc.time_scale}


def _table(argv: list[str]) -> int:
    ap = Parser(prog="python -m hil energy-table", description=energy_table_main.__doc__)
    common_options(ap, "out/energy_table")
    parallel_options(ap)
    ap.add_argument("--mode", default="closed", help="'closed' or 'open'")
    ap.add_argument("--p-acc0", type=float, default=3.0e5, help="initial accumulator "
                    "pressure [Pa abs]")
    args = ap.parse_args(argv)
    check_parallel(args)
    rig = rig_params(args.rig)
    ctl = check_mode(args.mode)
    from hil.cycles.loader import BUILTIN
    from hil.cycles.plots import plot_energy_table

    names = [n for n in BUILTIN if n.startswith("18t_")]
    cases = [{"name": n, "rig": rig, "mode": args.mode, "p_acc0": args.p_acc0,
              "controller": ctl} for n in names]
    res = sweep_all(table_case, cases, args, "18 t cycles", lambda r: f"cycle {r['name']}")
    cols = {r["name"].removeprefix("18t_").replace("_", " "): r["energies_J"] for r in res}
    md = (f"# Energies of the scaled 18 t cycles ({args.mode} loop), Table 4.1 layout\n\n"
          "Negative values exit the EHA; accumulator flow as simulated.\n\n"
          + energy_table(cols)
          + "\n| | " + " | ".join(cols) + " |\n|---|" + "---|" * len(cols) + "\n"
          + "| position RMSE [mm] | " + " | ".join(f"{r['rmse_mm']:.2f}" for r in res) + " |\n"
          + "| controller HOLD events | " + " | ".join(str(r["holds"]) for r in res) + " |\n"
          + "| scaling load/velocity/time | " + " | ".join(
              f"{r['load_scale']:.2f}/{r['velocity_scale']:.2f}/{r['time_scale']:.2f}"
              for r in res) + " |\n")
    fig = plot_energy_table(cols, title=f"Scaled 18 t cycles on the rig ({args.mode} loop)")
    write_outputs(args.out, "energy_table", md, {"mode": args.mode, "cycles": res}, fig,
                  run_provenance("python -m hil energy-table", argv, args))
    print(f"{len(res)} cycles; wrote {args.out}/")
    return 0


def energy_table_main(argv: list[str]) -> int:
    """Energies, eta1, eta2 and DR of the nine scaled 18 t cycles (Table 4.1 layout)."""
    return guard("python -m hil energy-table", _table, argv)
