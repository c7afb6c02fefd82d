"""``replay``: run a test suite in-process and write recording-free metrics, plots, report.

    replay --suite synthetic --out DIR [--workers 2] [--cases SUBSTRING]
    replay --suite synthetic --bus socketcan:vcan0 --out DIR
    replay --suite synthetic --bus socketcan:vcan0 --drive-bus socketcan:vcan1 \
           [--valve-bus socketcan:vcan2] --inverter cia402 --valves mapped --out DIR
    replay --suite synthetic --bus direct [--inverter cia402 --valves mapped] --out DIR
    replay --suite synthetic --cases q1_q2 --out DIR --live [--live-port 8765] [--live-mcap F]
    replay --suite synthetic --bus direct|INTERFACE:CHANNEL --plant-fmu F.fmu [--plant-map M]
    replay --suite random --seed N [--n 200] [--rig-spread] [--rig rig.toml] --out DIR

With ``--bus INTERFACE:CHANNEL`` every case runs in lockstep over that bus, the rig
and the controller daemon as separate processes; the recordings (BLF) stay in
``DIR/recordings`` and the metrics come from them. ``--inverter cia402`` and
``--valves mapped`` give both the daemon and the rig the real-drive protocols (the
simulated CiA 402 inverter at node 5, the valve driver of ``--valve-mapping``, default
the shipped example), on the drive bus ``--drive-bus`` if given (``--valve-bus``: the
valve driver on a bus of its own). ``--bus direct`` runs
the same lockstep with direct calls in this process and decodes its frames like a
recording: the result any bus gives in lockstep. ``--live`` streams the in-process
controller of the case being run to Foxglove (in-process or ``--bus direct``, one case
after the other; :mod:`hil.suite.live`, docs/live.md). ``--plant-fmu`` puts a user's
co-simulation FMU behind the rig's nodes in place of the built-in plant (docs/fmu.md).
``--suite random`` draws its cases (:mod:`hil.suite.random_suite`) into ``DIR/suite.toml``
and runs them; ``--rig`` runs any suite on another rig file.
Exit status: 0 all cases pass, 1
some fail, 2 usage error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from eha_ctrl.errors import EhaError
from hil.suite.cases import SYNTHETIC, load_suite
from hil.suite.report import write_report
from hil.suite.runner import run_cases

SUITES = {"synthetic": SYNTHETIC}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="replay", description="Replay a test suite in-process.")
    p.add_argument("--suite", default="synthetic",
                   help="synthetic (the shipped suite), random (drawn: --seed, --n) or the "
                   "path of a suite TOML file")
    p.add_argument("--seed", type=int, help="--suite random: the seed of the draw")
    p.add_argument("--n", type=int, default=200, help="--suite random: cases (default 200)")
    p.add_argument("--rig-spread", action="store_true",
                   help="--suite random: a rig variant per case (hil.suite.spread)")
    p.add_argument("--rig", default="", metavar="TOML",
                   help="rig parameter file the cases run on (default: the reference rig)")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--cases", default="", help="only cases whose name contains this")
    p.add_argument("--bus", default=None, metavar="INTERFACE:CHANNEL",
                   help="replay over this bus (e.g. socketcan:vcan0) instead of in-process")
    p.add_argument("--drive-bus", default=None, metavar="INTERFACE:CHANNEL",
                   help="with --bus: a separate bus for the cia402 / mapped drives")
    p.add_argument("--valve-bus", default=None, metavar="INTERFACE:CHANNEL",
                   help="with --bus and --valves mapped: the valve driver's own bus")
    p.add_argument("--inverter", default="own", choices=("own", "cia402"),
                   help="with --bus: the inverter protocol")
    p.add_argument("--valves", default="own", choices=("own", "mapped"),
                   help="with --bus: the valve-driver protocol")
    p.add_argument("--valve-mapping", default="", metavar="TOML",
                   help="--valves mapped: the mapping (default: the shipped example)")
    p.add_argument("--plant-fmu", default="", metavar="FMU",
                   help="with --bus: a co-simulation FMU as the rig's plant (extra 'fmu')")
    p.add_argument("--plant-map", default="", metavar="TOML",
                   help="--plant-fmu: its variables for the plant interface (default: the "
                   "project's own plant FMU's, hil/data/plant_fmu_map.toml)")
    p.add_argument("--no-progress", action="store_true")
    from eha_ctrl.daemon_tools import add_live_arguments

    add_live_arguments(p)
    return p


def suite_provenance(suite: Path, rig: str, command: list[str]) -> dict[str, Any]:
    """The suite run's provenance: the suite file, the rig file (``rig``, '' = the reference
    rig) and the controller file the suite runs on, the ``command`` line."""
    from eha_ctrl.params import default_params_path
    from eha_ctrl.provenance import provenance
    from hil.plant.params import default_rig_path

    return provenance({"suite": suite, "rig": Path(rig) if rig else default_rig_path(),
                       "controller": default_params_path()}, command)


def _suite_path(args: argparse.Namespace) -> Path:
    """The suite file to run: a shipped one, a path, or (``random``) the draw written to
    ``OUT/suite.toml`` first."""
    if args.suite != "random":
        if args.seed is not None or args.rig_spread:
            raise EhaError("--seed/--rig-spread: expected --suite random, but got --suite "
                           f"{args.suite}")
        return SUITES.get(args.suite, Path(args.suite))
    if args.seed is None:
        raise EhaError("--suite random: expected --seed N (hil.suite.random_suite: tuning "
                       "and evaluation seeds), but got none")
    if args.n < 1:
        raise EhaError(f"--n: expected >= 1, but got {args.n}")
    from eha_ctrl.paramfile import write_atomic
    from hil.plant.params import load_rig
    from hil.suite.random_suite import draw_suite

    text = draw_suite(args.seed, args.n, rig=load_rig(args.rig or None),
                      rig_spread=args.rig_spread)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "suite.toml"
    write_atomic(path, text)
    return path


def _drive_setup(args: argparse.Namespace) -> Any:
    """The drive protocols of a ``--bus`` run (None in-process); EhaError for options that
    do not go together."""
    if args.bus is None:
        if (args.drive_bus is not None or args.valve_bus is not None
                or args.inverter != "own" or args.valves != "own"):
            raise EhaError("expected --bus with --drive-bus, --inverter or --valves, but got "
                           "none")
        return None
    from hil.harness.bus_replay import parse_bus
    from hil.harness.direct import DriveSetup

    for b in (args.bus, args.drive_bus, args.valve_bus):
        if b is not None and b != "direct":
            parse_bus(b)
    seen = [args.bus]
    for opt, b in (("--drive-bus", args.drive_bus), ("--valve-bus", args.valve_bus)):
        if b is not None and ("direct" in (args.bus, b) or b in seen):
            raise EhaError(f"{opt} {b!r}: expected a bus of its own beside "
                           f"{', '.join(x for x in seen if x)}, but got it again")
        seen.append(b)
    if args.valve_bus is not None and args.valves != "mapped":
        raise EhaError(f"--valve-bus: expected --valves mapped, but got --valves {args.valves}")
    if args.drive_bus is not None and args.inverter == "own" and args.valves == "own":
        raise EhaError("--drive-bus: expected --inverter cia402 or --valves mapped "
                       "(the own protocol stays on --bus), but got neither")
    drives = DriveSetup(inverter=args.inverter, valves=args.valves, mapping=args.valve_mapping)
    if drives.valves == "mapped":
        from eha_ctrl.drives import load_mapping

        load_mapping(drives.mapping_path)  # a bad mapping fails before anything runs
    return drives


def _plant_setup(args: argparse.Namespace) -> Any:
    """The rig's plant (:class:`hil.harness.direct.PlantSetup`); an FMU plant is loaded and
    checked against its mapping once here, so a bad one fails before any case runs."""
    from hil.harness.direct import PlantSetup

    if args.plant_map and not args.plant_fmu:
        raise EhaError("--plant-map: expected --plant-fmu FMU as well, but got none")
    if args.plant_fmu and args.rig:
        raise EhaError("--rig: the rig file parametrises the built-in plant; with --plant-fmu "
                       "the FMU's parameters are set in --plant-map's [parameters]")
    if not args.plant_fmu:
        if args.rig:
            from hil.plant.params import load_rig

            load_rig(args.rig)  # a bad file fails here, before any case runs
        return PlantSetup(rig=str(Path(args.rig).resolve()) if args.rig else "")
    if args.bus is None:
        raise EhaError("--plant-fmu: expected --bus (direct or INTERFACE:CHANNEL): the FMU "
                       "runs behind the rig's bus nodes, but got no --bus")
    setup = PlantSetup(fmu=str(Path(args.plant_fmu).resolve()),
                       map=str(Path(args.plant_map).resolve()) if args.plant_map else "")
    setup.close(setup.make(0.05, 0.0))
    return setup


def replay_main(argv: list[str] | None = None) -> int:
    """Entry point of ``replay``; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        drives = _drive_setup(args)
        plant = _plant_setup(args)
    except EhaError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    if args.workers < 1:
        print(f"replay: expected --workers >= 1, but got {args.workers}", file=sys.stderr)
        return 2
    try:
        path = _suite_path(args)
        suite = load_suite(path)
        if args.bus is not None and any(c.variant for c in suite.cases):
            raise EhaError("--bus: expected a suite without rig variants (they run "
                           "in-process), but got cases with [case.rig]")
    except EhaError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    cases = [c for c in suite.cases if args.cases in c.name]
    if not cases:
        print(f"replay: expected cases matching {args.cases!r}, but got none", file=sys.stderr)
        return 2
    if args.live:
        from hil.suite.live import run_cases_live

        try:
            results = run_cases_live(cases, args, drives, plant)
        except EhaError as exc:
            print(f"replay: {exc}", file=sys.stderr)
            return 2
    elif args.bus is not None:
        from hil.suite.runner import run_cases_over_bus

        try:
            results = run_cases_over_bus(cases, args.bus, args.out,
                                         progress=not args.no_progress, drives=drives,
                                         drive_bus=args.drive_bus,
                                         valve_bus=args.valve_bus, plant=plant)
        except EhaError as exc:
            print(f"replay: {exc}", file=sys.stderr)
            return 2
    else:
        results = run_cases(cases, workers=args.workers, path=str(path),
                            progress=not args.no_progress, rig_path=plant.rig or None)
    title = f"Suite '{suite.name}'" + "".join(f", {k} {v}" for k, v in suite.info)
    report = write_report(args.out, results, title=title,
                          provenance=suite_provenance(path, plant.rig, [
                              "python", "-m", "hil", "replay",
                              *(sys.argv[1:] if argv is None else argv)]))
    n_pass = sum(m["passed"] for m, _ in results)
    print(f"{n_pass}/{len(results)} cases pass; report: {report}")
    return 0 if n_pass == len(results) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(replay_main())
