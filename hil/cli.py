"""Command line of the simulated rig and its tools.

    python -m hil replay --suite synthetic --out DIR      replay the synthetic test suite
    python -m hil simulate --out DIR                      open-loop plant run with plots
    python -m hil diagnose RECORDING [--model ...]        locate, explain and fit a mismatch
    python -m hil make-recording --case CASE --effect ID:NAME=VALUE --seed N --out FILE
    python -m hil check PATH                              validate a rig parameter file
    python -m hil tune-leads [--switch q1_q2] [--json OUT]  sweep the Diff-swap speed leads
    python -m hil rig --interface socketcan --channel vcan0 [--lockstep]   the rig on a bus
    python -m hil --version                               the project's version

Bad input ends with one line on stderr naming what was wrong, exit status 2,
and nothing written.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from eha_ctrl.errors import EhaError

PROG = "python -m hil"


def _delegate(module: str, func: str) -> Callable[[list[str]], int]:
    def run(argv: list[str]) -> int:
        import importlib

        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            raise EhaError(f"this command needs {module}, which is not installed: {exc}") from None
        result: int = getattr(mod, func)(argv)
        return result

    return run


def _simulate(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog=f"{PROG} simulate",
                                 description="Open-loop run of the plant on the bench scenario.")
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time [s]")
    ap.add_argument("--out", type=Path, default=Path("out/simulate"), help="output folder")
    args = ap.parse_args(argv)
    from hil.plant.params import load_rig

    rig = load_rig(args.rig)  # validate before anything is written
    if not 0.5 <= args.duration <= 3600.0:
        raise EhaError(f"--duration [s]: expected 0.5 <= value <= 3600, but got {args.duration}")
    import time

    from eha_ctrl.paramfile import write_atomic
    from hil.plant import Plant
    from hil.plant.plots import plot_trace, save_figure
    from hil.plant.scenarios import bench_profile

    cmds, ic = bench_profile(rig, args.duration)
    t0 = time.perf_counter()
    plant = Plant(rig, initial=ic)
    trace = plant.run(cmds)
    wall = time.perf_counter() - t0
    save_figure(plot_trace(trace, cmds, "open-loop bench scenario"), args.out / "trace.png")
    summary = {
        "simulated_s": float(trace.t[-1]),
        "wall_s": round(wall, 3),
        "energies_J": {k: round(v, 3) for k, v in plant.energies().items()},
        "min_abs_pressure_bar": round(float(trace.alg[:, :5].min()) / 1e5, 3),
        "max_pressure_bar": round(float(trace.alg[:, :5].max()) / 1e5, 3),
    }
    write_atomic(args.out / "summary.json", json.dumps(summary, indent=2) + "\n")
    print(f"simulated {summary['simulated_s']:.1f} s in {wall:.2f} s; wrote {args.out}/")
    return 0


def _check(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog=f"{PROG} check", description="Validate a rig parameter file.")
    ap.add_argument("path", type=Path)
    args = ap.parse_args(argv)
    from hil.plant.params import load_rig

    load_rig(args.path)
    print(f"{args.path}: ok")
    return 0


COMMANDS: dict[str, tuple[Callable[[list[str]], int], str]] = {
    "replay": (_delegate("hil.suite.cli", "replay_main"), "replay a test case or suite"),
    "simulate": (_simulate, "open-loop plant run on the bench scenario"),
    "diagnose": (_delegate("hil.rigmodel.cli", "diagnose_main"), "diagnose a recording"),
    "make-recording": (_delegate("hil.rigmodel.make_recording", "make_recording_main"),
                       "simulate a recording with effects switched on"),
    "check": (_check, "validate a rig parameter file"),
    "rig": (_delegate("hil.harness.rig_process", "main"), "run the simulated rig on a bus"),
    "cycle": (_delegate("hil.cycles.cli", "cycle_main"),
              "run a load cycle with the outer position loop: tracking, energy, plots"),
    "losses": (_delegate("hil.cycles.cli", "losses_main"), "loss breakdown per component"),
    "efficiency-map": (_delegate("hil.cycles.cli", "efficiency_map_main"),
                       "quasi-stationary efficiency map per quadrant (Fig. 4.3)"),
    "grid": (_delegate("hil.cycles.cli", "grid_main"),
             "velocity x force scaling grid of a load cycle (Table 4.2)"),
    "energy-table": (_delegate("hil.cycles.cli", "energy_table_main"),
                     "energies and efficiencies per actuator and cycle (Table 4.1)"),
    "tune-leads": (_delegate("hil.suite.leads", "tune_leads_main"),
                   "sweep the Diff-swap speed leads on a rig and fit their lines "
                   "(sync.speed_lead_*)"),
    "fmu": (_delegate("hil.plant_fmu", "fmu_main"),
            "build the simulated rig as an FMI 2.0 co-simulation FMU"),
}


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(__doc__.strip())
        print("\ncommands:")
        for name, (_, doc) in COMMANDS.items():
            print(f"  {name:15s} {doc}")
        return 0 if args else 2
    if args[0] == "--version":
        from eha_ctrl.provenance import project_version

        print(f"{PROG} (eha-ctrl) {project_version()}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"{PROG}: error: unknown command {name!r} (expected one of: "
              f"{', '.join(COMMANDS)})", file=sys.stderr)
        return 2
    try:
        return COMMANDS[name][0](rest)
    except EhaError as exc:
        print(f"{PROG} {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG} {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
