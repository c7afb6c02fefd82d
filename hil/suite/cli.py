"""``replay``: run a test suite in-process and write recording-free metrics, plots, report.

    replay --suite synthetic --out DIR [--workers 2] [--cases SUBSTRING]
    replay --suite synthetic --bus socketcan:vcan0 --out DIR

With ``--bus INTERFACE:CHANNEL`` every case runs in lockstep over that bus, the rig
and the controller daemon as separate processes; the recordings (BLF) stay in
``DIR/recordings`` and the metrics come from them. Exit status: 0 all cases pass,
1 some fail, 2 usage error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from eha_ctrl.errors import EhaError
from hil.suite.cases import SYNTHETIC, load_suite
from hil.suite.report import write_report
from hil.suite.runner import run_cases

SUITES = {"synthetic": SYNTHETIC}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="replay", description="Replay a test suite in-process.")
    p.add_argument("--suite", default="synthetic",
                   help="suite name (synthetic) or path to a suite TOML file")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--cases", default="", help="only cases whose name contains this")
    p.add_argument("--bus", default=None, metavar="INTERFACE:CHANNEL",
                   help="replay over this bus (e.g. socketcan:vcan0) instead of in-process")
    p.add_argument("--no-progress", action="store_true")
    return p


def replay_main(argv: list[str] | None = None) -> int:
    """Entry point of ``replay``; returns the exit status."""
    args = _parser().parse_args(argv)
    if args.bus is not None:
        from hil.bus_replay import parse_bus

        try:
            parse_bus(args.bus)
        except EhaError as exc:
            print(f"replay: {exc}", file=sys.stderr)
            return 2
    if args.workers < 1:
        print(f"replay: expected --workers >= 1, but got {args.workers}", file=sys.stderr)
        return 2
    path = SUITES.get(args.suite, Path(args.suite))
    try:
        suite = load_suite(path)
    except EhaError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    cases = [c for c in suite.cases if args.cases in c.name]
    if not cases:
        print(f"replay: expected cases matching {args.cases!r}, but got none", file=sys.stderr)
        return 2
    if args.bus is not None:
        from hil.suite.runner import run_cases_over_bus

        try:
            results = run_cases_over_bus(cases, args.bus, args.out,
                                         progress=not args.no_progress)
        except EhaError as exc:
            print(f"replay: {exc}", file=sys.stderr)
            return 2
    else:
        results = run_cases(cases, workers=args.workers, path=str(path),
                            progress=not args.no_progress)
    report = write_report(args.out, results, title=f"Suite '{suite.name}'")
    n_pass = sum(m["passed"] for m, _ in results)
    print(f"{n_pass}/{len(results)} cases pass; report: {report}")
    return 0 if n_pass == len(results) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(replay_main())
