"""Command-line functions of the load-cycle and energy analysis, ``main(argv) -> int`` each.

* :func:`efficiency_map_main` — quasi-stationary efficiency map per quadrant (Fig. 4.3)
* :func:`grid_main` — eta2 and DR over the 25/50/75/100 % velocity x force grid (Table 4.2)
* :func:`cycle_main` — run one load cycle: tracking metrics, energies, Fig. 4.4-style plot
* :func:`losses_main` — loss breakdown per component of one run (table and bar chart)
* :func:`energy_table_main` — energies, eta1, eta2, DR of the scaled 18 t cycles (Table 4.1)

Each writes PNG + Markdown + JSON into ``--out`` (atomically: a file is either the old one
or the complete new one). Bad input ends with one line on stderr naming the option, file or
line, exit status 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from eha_ctrl.errors import EhaError

__all__ = ["cycle_main", "efficiency_map_main", "energy_table_main", "grid_main", "losses_main"]

GRID_LEVELS = (0.25, 0.5, 0.75, 1.0)


class UsageError(EhaError, ValueError):
    """A command-line value is invalid."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option as one UsageError line instead of usage + exit."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _guard(prog: str, body: Callable[[list[str]], int], argv: Sequence[str]) -> int:
    try:
        return body(list(argv))
    except (EhaError, ValueError, KeyError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2


def _common(ap: argparse.ArgumentParser, out: str) -> None:
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    ap.add_argument("--out", type=Path, default=Path(out), help="output folder")


def _parallel(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")
    ap.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check_parallel(args: argparse.Namespace) -> None:
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers: expected either --scheduler or --workers, but got both")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected >= 1, but got {args.workers}")


def _load_rig(path: Path | None) -> Any:
    from hil.plant.params import load_rig

    return load_rig(path)


def _write(out: Path, stem: str, md: str, data: dict[str, Any], fig: Any) -> None:
    from eha_ctrl.paramfile import write_atomic
    from hil.plant.plots import save_figure

    out.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out / f"{stem}.png")
    write_atomic(out / f"{stem}.md", md)
    write_atomic(out / f"{stem}.json", json.dumps(_plain(data), indent=2, allow_nan=False)
                 + "\n")


def _plain(obj: Any) -> Any:
    """JSON-safe copy: non-finite floats become null, tuples lists, numpy scalars Python."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else x


# ------------------------------------------------------------------ cycles
def resolve_cycle(spec: str, rig: Any, scaling: str) -> Any:
    """A shipped cycle name or a CSV path -> ScaledCycle. ``scaling``: 'fit' or 'none'.

    The shipped 1.8 t arm cycle is native to the reference rig and is never scaled.
    """
    from hil.cycles.loader import BUILTIN, load_builtin, load_cycle
    from hil.cycles.scaling import REFERENCE_SCALING, scale_cycle, to_rig

    if scaling not in ("fit", "none"):
        raise UsageError(f"--scaling: expected 'fit' or 'none', but got {scaling!r}")
    if spec in BUILTIN:
        cyc = load_builtin(spec)
        native = spec.startswith("1.8t")
    else:
        p = Path(spec)
        if not p.suffix.lower() == ".csv":
            raise UsageError(f"--cycle: expected one of {sorted(BUILTIN)} or a .csv file, "
                             f"but got {spec!r}")
        cyc = load_cycle(p)
        native = scaling == "none"
    try:
        if native:
            return to_rig(cyc, rig, REFERENCE_SCALING)
        return scale_cycle(cyc, rig, REFERENCE_SCALING)
    except ValueError as exc:
        raise UsageError(f"--cycle {spec}: {exc}") from None


def _cycle_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--cycle", default="1.8t_dig_dump_arm",
                    help="shipped cycle name or a CSV file (t [s], x [m], F [N] | p_load [Pa])")
    ap.add_argument("--scaling", default="fit", help="CSV files: 'fit' (four-step scaling "
                    "onto the rig) or 'none' (already sized for it)")
    ap.add_argument("--mode", default="closed", help="'closed' (controller with position "
                    "loop) or 'open' (valve sequencing, no feedback)")
    ap.add_argument("--p-acc0", type=float, default=3.0e5, help="initial accumulator "
                    "pressure [Pa abs]")


def _check_mode(mode: str) -> Any:
    """Validate --mode; for 'closed' load the controller's parameters once (else None)."""
    from hil.cycles.runner import MODES, closed_loop_available

    if mode not in MODES:
        raise UsageError(f"--mode: expected one of {MODES}, but got {mode!r}")
    if mode == "closed":
        why = closed_loop_available()
        if why:
            raise UsageError(f"--mode closed: expected the closed loop available, but got {why}")
        from eha_ctrl.params import load_params

        return load_params()
    return None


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


def _cycle(argv: list[str]) -> int:
    ap = _Parser(prog="python -m hil cycle", description=cycle_main.__doc__)
    _common(ap, "out/cycle")
    _cycle_args(ap)
    ap.add_argument("--plot-until", type=float, default=13.0,
                    help="end of the detail plot [s] (paper: first 13 s); <= 0 = whole run")
    ap.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    args = ap.parse_args(argv)
    rig = _load_rig(args.rig)
    ctl = _check_mode(args.mode)
    sc = resolve_cycle(args.cycle, rig, args.scaling)
    from hil.cycles.energy import loss_breakdown
    from hil.cycles.plots import plot_cycle
    from hil.cycles.runner import evaluate, run_cycle

    run = run_cycle(sc, rig, mode=args.mode, p_acc0=args.p_acc0, seed=args.seed,
                    controller_params=ctl)
    if run.error:
        raise EhaError(f"cycle {sc.name}: expected the run to finish, but the plant failed: "
                       f"{run.error}")
    m = evaluate(run, rig, max_lag=0.5)
    t_max = args.plot_until if args.plot_until > 0 else None
    fig = plot_cycle(run, rig, t_max=t_max, title=f"{sc.name} ({args.mode} loop)")
    lb = loss_breakdown(run.energy, stored_change=0.0, eha_stored_change=0.0)
    data = {"cycle": sc.name, "mode": args.mode, "duration_s": sc.duration,
            "load_scale": sc.load_scale, "velocity_scale": sc.velocity_scale,
            "time_scale": sc.time_scale, **m.as_dict(),
            "losses_J": {k: round(v, 2) for k, v in lb.groups.items()},
            "events": len(run.events),
            "holds": sum(1 for e in run.events if getattr(e, "kind", "") == "hold")}
    md = (f"# Load cycle {sc.name} ({args.mode} loop)\n\n"
          f"duration {sc.duration:.2f} s; scaling: load x{sc.load_scale:.3f}, "
          f"velocity x{sc.velocity_scale:.3f}, moving time x{sc.time_scale:.3f}\n\n"
          f"| metric | value |\n|---|---|\n| position RMSE | {m.rmse_mm:.2f} mm |\n"
          f"| ITAE | {m.itae:.3f} m*s^2 |\n"
          f"| delay velocity request -> rod velocity | {m.delay_ms:.1f} ms |\n"
          f"| delay velocity request -> pump-speed velocity f(rpm) | "
          f"{m.delay_speed_ms:.1f} ms |\n"
          f"| delay cycle velocity reference -> rod velocity | "
          f"{m.delay_reference_ms:.1f} ms |\n"
          f"| peak rod power | {m.peak_power / 1e3:.2f} kW |\n\n"
          "## Energies (accumulator flow: simulated / estimated (A_pist-A_ann)*v)\n\n"
          + energy_table({"true flow": m.energies.as_dict(),
                          "estimated flow": m.energies_estimate.as_dict()}))
    _write(args.out, "cycle", md, data, fig)
    print(f"{sc.name}: RMSE {m.rmse_mm:.2f} mm, ITAE {m.itae:.3f}, delay {m.delay_ms:.0f} ms, "
          f"eta2 {m.energies.as_dict()['eta2']:.1%}, DR {m.energies.as_dict()['dr']:.2f}; "
          f"wrote {args.out}/")
    return 0


def cycle_main(argv: list[str]) -> int:
    """Run one load cycle on the simulated rig: metrics, energies and a Fig. 4.4-style plot."""
    return _guard("python -m hil cycle", _cycle, argv)


# ------------------------------------------------------------------ losses
def _losses(argv: list[str]) -> int:
    ap = _Parser(prog="python -m hil losses", description=losses_main.__doc__)
    _common(ap, "out/losses")
    _cycle_args(ap)
    ap.add_argument("--bench", action="store_true",
                    help="use the 20 s open-loop bench scenario instead of a cycle")
    args = ap.parse_args(argv)
    rig = _load_rig(args.rig)
    from hil.cycles.energy import eha_stored_energy, loss_breakdown
    from hil.cycles.plots import plot_losses
    from hil.plant import Plant

    if args.bench:
        from hil.plant.scenarios import bench_profile

        cmds, ic = bench_profile(rig, 20.0)
        plant = Plant(rig, initial=ic)
        e0, s0 = plant.stored_energy(), eha_stored_energy(plant.y, plant.params)
        plant.run(cmds)
        lb = loss_breakdown(plant.energies(), stored_change=plant.stored_energy() - e0,
                            eha_stored_change=eha_stored_energy(plant.y, plant.params) - s0)
        name = "open-loop bench scenario (20 s)"
        note = ""
    else:
        ctl = _check_mode(args.mode)
        sc = resolve_cycle(args.cycle, rig, args.scaling)
        from hil.cycles.runner import run_cycle

        run = run_cycle(sc, rig, mode=args.mode, p_acc0=args.p_acc0, seed=0,
                        controller_params=ctl)
        if run.error:
            raise EhaError(f"cycle {sc.name}: expected the run to finish, but got {run.error}")
        known = math.isfinite(run.stored_change)
        lb = loss_breakdown(run.energy, stored_change=run.stored_change if known else 0.0,
                            eha_stored_change=run.eha_stored_change if known else 0.0)
        name = f"{sc.name} ({args.mode} loop)"
        note = "" if known else (" The closed-loop run does not report its stored energies; "
                                 "they are taken as 0 (both ends at rest), so the residual "
                                 "includes the change of oil compression and gas energy.")
    eha = {k: v for k, v in lb.groups.items() if not k.startswith("rig")}
    rig_loss = {k: v for k, v in lb.groups.items() if k.startswith("rig")}
    total = sum(eha.values())
    md = (f"# Loss breakdown: {name}\n\n| EHA component | loss [kJ] | share of EHA loss |\n"
          "|---|---|---|\n"
          + "".join(f"| {k} | {v / 1e3:.3f} | {100 * v / total:.1f} % |\n"
                    for k, v in eha.items())
          + f"| **EHA total** | {total / 1e3:.3f} | 100 % |\n"
          + "".join(f"| {k} (outside the EHA) | {v / 1e3:.3f} | |\n"
                    for k, v in rig_loss.items())
          + f"\nEHA balance (electric + rod work - accumulator = losses + stored): residual "
          f"{lb.eha_residual / 1e3:.4f} kJ = {100 * lb.eha_closure:.2f} % of its throughput. "
          f"Whole plant (electric + rig supply): residual {lb.residual / 1e3:.3f} kJ = "
          f"{100 * lb.closure:.2f} %.{note}\n")
    data = {"run": name, "losses_J": lb.groups, "inputs_J": lb.inputs,
            "stored_change_J": lb.stored_change, "residual_J": lb.residual,
            "closure": lb.closure, "eha_loss_J": lb.eha_loss,
            "eha_residual_J": lb.eha_residual, "eha_closure": lb.eha_closure}
    fig = plot_losses(eha, title=f"EHA losses: {name}")
    _write(args.out, "losses", md, data, fig)
    print(f"losses of {name}: EHA {lb.eha_loss / 1e3:.2f} kJ, EHA balance closes to "
          f"{100 * lb.eha_closure:.2f} %; wrote {args.out}/")
    return 0


def losses_main(argv: list[str]) -> int:
    """Loss breakdown per component (inverter+motor, pump, valves, cylinder, rig)."""
    return _guard("python -m hil losses", _losses, argv)


# ------------------------------------------------------------------ efficiency map
def _effmap(argv: list[str]) -> int:
    ap = _Parser(prog="python -m hil efficiency-map",
                                 description=efficiency_map_main.__doc__)
    _common(ap, "out/efficiency_map")
    _parallel(ap)
    ap.add_argument("--speeds", help="comma-separated |v| [m/s] (default: 25 ... 200 mm/s)")
    ap.add_argument("--forces", help="comma-separated |F| [N] (default: 2.5 ... 40 kN)")
    ap.add_argument("--driver", default="closed", help="'closed' (the controller in velocity "
                    "mode) or 'open' (valves sequenced by hand per quadrant)")
    args = ap.parse_args(argv)
    _check_parallel(args)
    rig = _load_rig(args.rig)
    from hil.cycles.effmap import (
        REFERENCE_FORCES,
        REFERENCE_SPEEDS,
        map_cases,
        peak_efficiency,
        run_point,
    )
    from hil.cycles.plots import plot_efficiency_map
    from hil.harness.sweep import sweep

    speeds = _floats("--speeds", args.speeds, REFERENCE_SPEEDS, 1e-3, 1.0)
    forces = _floats("--forces", args.forces, REFERENCE_FORCES, 0.0, 1e6)
    if args.driver not in ("open", "closed"):
        raise UsageError(f"--driver: expected 'open' or 'closed', but got {args.driver!r}")
    ctl = _check_mode(args.driver)
    cases = map_cases(speeds=speeds, forces=forces, quadrants=("Q1", "Q2", "Q3", "Q4"),
                      rig=rig, driver=args.driver, controller_params=ctl)
    from hil.cycles.openloop import steady_point

    for c in cases:  # reject impossible points before anything runs
        s = c["settings"]
        steady_point(rig, c["quadrant"], c["speed"], c["force"], window=s.window,
                     margin=s.margin, valving=s.valving, p_acc0=s.p_acc0, period=s.period)
    res = sweep(run_point, cases, scheduler=args.scheduler, workers=args.workers,
                progress=not args.no_progress, desc="efficiency map")
    peak = peak_efficiency(res)
    fig = plot_efficiency_map(res, title=f"EHA efficiency map (quasi-stationary, Eq. 4.2, "
                                         f"{args.driver} loop)")
    md = (f"# Efficiency map ({args.driver} loop)\n\nQuasi-stationary points, 400 ms "
          "before deceleration; "
          "eta = E_out/E_in over rod, DC side and accumulator (true flow).\n\n"
          "| quadrant | peak efficiency | valid points |\n|---|---|---|\n"
          + "".join(f"| {q} | {p:.1f} % | "
                    f"{sum(1 for r in res if r['quadrant'] == q and r['valid'])} |\n"
                    for q, p in peak.items()))
    md += ("\n| quadrant | v [mm/s] | F [kN] | eta | eta (estimated acc. flow) | valid |\n"
           "|---|---|---|---|---|---|\n"
           + "".join(f"| {r['quadrant']} | {r['v'] * 1e3:.0f} | {r['force'] / 1e3:.1f} | "
                     f"{r['eta']:.3f} | {r['eta_estimate']:.3f} | {r['valid']} |\n"
                     for r in res))
    data = {"driver": args.driver, "eff_peak_pct": {q: _finite(p) for q, p in peak.items()},
            "points": [{k: (_finite(v) if isinstance(v, float) else v) for k, v in r.items()}
                       for r in res]}
    _write(args.out, "efficiency_map", md, data, fig)
    print("peak efficiency " + ", ".join(f"{q} {p:.1f} %" for q, p in peak.items())
          + f"; wrote {args.out}/")
    return 0


def _floats(opt: str, text: str | None, default: Sequence[float], lo: float,
            hi: float) -> tuple[float, ...]:
    if text is None:
        return tuple(default)
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        raise UsageError(f"{opt}: expected comma-separated numbers, but got {text!r}") from None
    bad = [v for v in vals if not lo <= v <= hi]
    if bad:
        raise UsageError(f"{opt}: expected values in [{lo}, {hi}], but got {bad}")
    return vals


def efficiency_map_main(argv: list[str]) -> int:
    """Quasi-stationary efficiency map per quadrant with 0.5/2/4 kW isolines (Fig. 4.3)."""
    return _guard("python -m hil efficiency-map", _effmap, argv)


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
    ap = _Parser(prog="python -m hil grid", description=grid_main.__doc__)
    _common(ap, "out/grid")
    _cycle_args(ap)
    _parallel(ap)
    ap.add_argument("--levels", help="comma-separated scale factors (default 0.25,0.5,0.75,1)")
    args = ap.parse_args(argv)
    _check_parallel(args)
    rig = _load_rig(args.rig)
    ctl = _check_mode(args.mode)
    levels = _floats("--levels", args.levels, GRID_LEVELS, 0.01, 1.0)
    sc = resolve_cycle(args.cycle, rig, args.scaling)
    from hil.harness.sweep import grid, sweep

    cases = [{**g, "cycle": sc, "rig": rig, "mode": args.mode, "p_acc0": args.p_acc0,
              "controller": ctl} for g in grid(v=levels, f=levels)]
    res = sweep(grid_case, cases, scheduler=args.scheduler, workers=args.workers,
                progress=not args.no_progress, desc="grid")
    failed = [r for r in res if r["error"]]
    if failed:
        raise EhaError(f"grid cell v={failed[0]['v']}, F={failed[0]['f']}: expected the run "
                       f"to finish, but got {failed[0]['error']}")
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
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for a, key, label in ((ax[0], "eta2", "eta2 [-]"), (ax[1], "dr", "DR [-]")):
        z = np.array([[cell[(v, f)][key] for f in levels] for v in levels])
        im = a.imshow(z, origin="lower", cmap="viridis" if key == "eta2" else "magma_r")
        a.set_xticks(range(len(levels)), [f"{f:.0%}" for f in levels])
        a.set_yticks(range(len(levels)), [f"{v:.0%}" for v in levels])
        a.set_xlabel("force scale")
        a.set_ylabel("velocity scale")
        for i in range(len(levels)):
            for j in range(len(levels)):
                r_, g_, b_, _ = im.cmap(im.norm(z[i, j]))
                ink = "k" if 0.299 * r_ + 0.587 * g_ + 0.114 * b_ > 0.5 else "w"
                a.text(j, i, f"{z[i, j]:.2f}", ha="center", va="center", color=ink, fontsize=8)
        fig.colorbar(im, ax=a, label=label)
    fig.suptitle(f"{sc.name}: linear scalings of velocity and load ({args.mode} loop)")
    fig.tight_layout()
    data = {"cycle": sc.name, "mode": args.mode, "levels": list(levels),
            "cells": [{k: v for k, v in r.items() if k != "energies_J"} | {
                "energies_J": r["energies_J"]} for r in res]}
    _write(args.out, "grid", md, data, fig)
    print(f"grid of {len(res)} runs of {sc.name}; wrote {args.out}/")
    return 0


def grid_main(argv: list[str]) -> int:
    """eta2 and DR of a cycle over a velocity x force scaling grid (Table 4.2)."""
    return _guard("python -m hil grid", _grid, argv)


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
    ap = _Parser(prog="python -m hil energy-table",
                                 description=energy_table_main.__doc__)
    _common(ap, "out/energy_table")
    _parallel(ap)
    ap.add_argument("--mode", default="closed", help="'closed' or 'open'")
    ap.add_argument("--p-acc0", type=float, default=3.0e5, help="initial accumulator "
                    "pressure [Pa abs]")
    args = ap.parse_args(argv)
    _check_parallel(args)
    rig = _load_rig(args.rig)
    ctl = _check_mode(args.mode)
    from hil.cycles.loader import BUILTIN
    from hil.harness.sweep import sweep

    names = [n for n in BUILTIN if n.startswith("18t_")]
    cases = [{"name": n, "rig": rig, "mode": args.mode, "p_acc0": args.p_acc0,
              "controller": ctl} for n in names]
    res = sweep(table_case, cases, scheduler=args.scheduler, workers=args.workers,
                progress=not args.no_progress, desc="18 t cycles")
    failed = [r for r in res if r["error"]]
    if failed:
        raise EhaError(f"cycle {failed[0]['name']}: expected the run to finish, but got "
                       f"{failed[0]['error']}")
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
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(cols))
    for k, (key, label) in enumerate((("eta1", "eta1"), ("eta2", "eta2"))):
        ax[0].bar(x + (k - 0.5) * 0.4, [c[key] for c in cols.values()], 0.4, label=label)
    ax[0].set_ylabel("efficiency [-]")
    ax[0].legend()
    ax[1].bar(x, [c["dr"] for c in cols.values()], 0.6, color="C3")
    ax[1].set_ylabel("dissipation ratio [-]")
    for a in ax:
        a.set_xticks(x, list(cols), rotation=40, ha="right", fontsize=8)
        a.grid(axis="y", alpha=0.3)
    fig.suptitle(f"Scaled 18 t cycles on the rig ({args.mode} loop)")
    fig.tight_layout()
    _write(args.out, "energy_table", md, {"mode": args.mode, "cycles": res}, fig)
    print(f"{len(res)} cycles; wrote {args.out}/")
    return 0


def energy_table_main(argv: list[str]) -> int:
    """Energies, eta1, eta2 and DR of the nine scaled 18 t cycles (Table 4.1 layout)."""
    return _guard("python -m hil energy-table", _table, argv)
