"""Command-line functions of the load-cycle and energy analysis, ``main(argv) -> int`` each.

* :func:`efficiency_map_main` — quasi-stationary efficiency map per quadrant (Fig. 4.3)
* :func:`grid_main` — eta2 and DR over the 25/50/75/100 % velocity x force grid (Table 4.2)
* :func:`cycle_main` — run one load cycle: tracking metrics, energies, Fig. 4.4-style plot
* :func:`losses_main` — loss breakdown per component of one run (table and bar chart)
* :func:`energy_table_main` — energies, eta1, eta2, DR of the scaled 18 t cycles (Table 4.1)

The two table commands live in :mod:`hil.cycles.cli_tables`, what all share in
:mod:`hil.cycles.cli_common`. Each writes PNG + Markdown + JSON into ``--out`` (atomically:
a file is either the old one or the complete new one). Bad input ends with one line on
stderr naming the option, file or line, exit status 2, and nothing written.
"""

from __future__ import annotations

import math

from eha_ctrl.errors import EhaError
from hil.cycles.cli_common import (
    Parser,
    UsageError,
    check_mode,
    check_parallel,
    common_options,
    cycle_options,
    finite,
    floats,
    guard,
    parallel_options,
    resolve_cycle,
    rig_params,
    run_provenance,
    write_outputs,
)
from hil.cycles.cli_tables import energy_table, energy_table_main, grid_main

__all__ = ["UsageError", "cycle_main", "efficiency_map_main", "energy_table_main", "grid_main",
           "losses_main", "resolve_cycle"]


# ------------------------------------------------------------------ cycles
def _cycle(argv: list[str]) -> int:
    ap = Parser(prog="python -m hil cycle", description=cycle_main.__doc__)
    common_options(ap, "out/cycle")
    cycle_options(ap)
    ap.add_argument("--plot-until", type=float, default=13.0,
                    help="end of the detail plot [s] (paper: first 13 s); <= 0 = whole run")
    ap.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    args = ap.parse_args(argv)
    rig = rig_params(args.rig)
    ctl = check_mode(args.mode)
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
    write_outputs(args.out, "cycle", md, data, fig,
                  run_provenance("python -m hil cycle", argv, args))
    print(f"{sc.name}: RMSE {m.rmse_mm:.2f} mm, ITAE {m.itae:.3f}, delay {m.delay_ms:.0f} ms, "
          f"eta2 {m.energies.as_dict()['eta2']:.1%}, DR {m.energies.as_dict()['dr']:.2f}; "
          f"wrote {args.out}/")
    return 0


def cycle_main(argv: list[str]) -> int:
    """Run one load cycle on the simulated rig: metrics, energies and a Fig. 4.4-style plot."""
    return guard("python -m hil cycle", _cycle, argv)


# ------------------------------------------------------------------ losses
def _losses(argv: list[str]) -> int:
    ap = Parser(prog="python -m hil losses", description=losses_main.__doc__)
    common_options(ap, "out/losses")
    cycle_options(ap)
    ap.add_argument("--bench", action="store_true",
                    help="use the 20 s open-loop bench scenario instead of a cycle")
    args = ap.parse_args(argv)
    rig = rig_params(args.rig)
    from hil.cycles.energy import RIG_LOSS_GROUPS, eha_stored_energy, loss_breakdown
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
        ctl = check_mode(args.mode)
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
    eha = {k: v for k, v in lb.groups.items() if k not in RIG_LOSS_GROUPS}
    rig_loss = {k: v for k, v in lb.groups.items() if k in RIG_LOSS_GROUPS}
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
    write_outputs(args.out, "losses", md, data, fig,
                  run_provenance("python -m hil losses", argv, args))
    print(f"losses of {name}: EHA {lb.eha_loss / 1e3:.2f} kJ, EHA balance closes to "
          f"{100 * lb.eha_closure:.2f} %; wrote {args.out}/")
    return 0


def losses_main(argv: list[str]) -> int:
    """Loss breakdown per component (inverter+motor, pump, valves, cylinder, rig)."""
    return guard("python -m hil losses", _losses, argv)


# ------------------------------------------------------------------ efficiency map
def _effmap(argv: list[str]) -> int:
    ap = Parser(prog="python -m hil efficiency-map", description=efficiency_map_main.__doc__)
    common_options(ap, "out/efficiency_map")
    parallel_options(ap)
    ap.add_argument("--speeds", help="comma-separated |v| [m/s] (default: 25 ... 200 mm/s)")
    ap.add_argument("--forces", help="comma-separated |F| [N] (default: 2.5 ... 40 kN)")
    ap.add_argument("--driver", default="closed", help="'closed' (the controller in velocity "
                    "mode) or 'open' (valves sequenced by hand per quadrant)")
    args = ap.parse_args(argv)
    check_parallel(args)
    rig = rig_params(args.rig)
    from hil.cycles.effmap import (
        REFERENCE_FORCES,
        REFERENCE_SPEEDS,
        map_cases,
        peak_efficiency,
        run_point,
    )
    from hil.cycles.plots import plot_efficiency_map
    from hil.harness.sweep import sweep

    speeds = floats("--speeds", args.speeds, REFERENCE_SPEEDS, 1e-3, 1.0)
    forces = floats("--forces", args.forces, REFERENCE_FORCES, 0.0, 1e6)
    if args.driver not in ("open", "closed"):
        raise UsageError(f"--driver: expected 'open' or 'closed', but got {args.driver!r}")
    ctl = check_mode(args.driver)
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
    data = {"driver": args.driver, "eff_peak_pct": {q: finite(p) for q, p in peak.items()},
            "points": [{k: (finite(v) if isinstance(v, float) else v) for k, v in r.items()}
                       for r in res]}
    write_outputs(args.out, "efficiency_map", md, data, fig,
                  run_provenance("python -m hil efficiency-map", argv, args))
    print("peak efficiency " + ", ".join(f"{q} {p:.1f} %" for q, p in peak.items())
          + f"; wrote {args.out}/")
    return 0


def efficiency_map_main(argv: list[str]) -> int:
    """Quasi-stationary efficiency map per quadrant with 0.5/2/4 kW isolines (Fig. 4.3)."""
    return guard("python -m hil efficiency-map", _effmap, argv)
