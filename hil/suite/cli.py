"""``replay``: run a test suite in-process and write recording-free metrics, plots, report.

    replay --suite synthetic --out DIR [--workers 2] [--cases SUBSTRING]

Exit status: 0 all cases pass, 1 some fail, 2 usage error. Over-the-bus replay
(``--bus``) is not available yet and is rejected.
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
    p.add_argument("--bus", default=None, help="(not available yet) replay over a bus")
    p.add_argument("--no-progress", action="store_true")
    return p


def replay_main(argv: list[str] | None = None) -> int:
    """Entry point of ``replay``; returns the exit status."""
    args = _parser().parse_args(argv)
    if args.bus is not None:
        print(f"replay: expected an in-process replay (no --bus), but got --bus {args.bus}: "
              "over-the-bus replay is not available yet", file=sys.stderr)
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
    results = run_cases(cases, workers=args.workers, path=str(path),
                        progress=not args.no_progress)
    report = write_report(args.out, results, title=f"Suite '{suite.name}'")
    n_pass = sum(m["passed"] for m, _ in results)
    print(f"{n_pass}/{len(results)} cases pass; report: {report}")
    return 0 if n_pass == len(results) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(replay_main())
