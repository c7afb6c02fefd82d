"""What the load-cycle commands share: the parser, the error guard, options, output files.

A bad option or input raises :class:`UsageError` (or another :class:`EhaError`);
:func:`guard` turns it into one line on stderr and exit status 2. :func:`write_outputs`
writes PNG + Markdown + JSON atomically (a file is either the old one or the complete new one).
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


class UsageError(EhaError, ValueError):
    """A command-line value is invalid."""


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad option as one UsageError line instead of usage + exit."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def guard(prog: str, body: Callable[[list[str]], int], argv: Sequence[str]) -> int:
    """``body(argv)``; a bad input ends as one line ``PROG: error: ...`` on stderr, status 2."""
    try:
        return body(list(argv))
    except (EhaError, ValueError, KeyError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2


def common_options(ap: argparse.ArgumentParser, out: str) -> None:
    """``--rig`` and ``--out`` (default ``out``)."""
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    ap.add_argument("--out", type=Path, default=Path(out), help="output folder")


def parallel_options(ap: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers``, ``--no-progress`` of the commands that sweep."""
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")
    ap.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_parallel(args: argparse.Namespace) -> None:
    """Either ``--scheduler`` or ``--workers`` (>= 1), not both."""
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers: expected either --scheduler or --workers, but got both")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected >= 1, but got {args.workers}")


def rig_params(path: Path | None) -> Any:
    """The rig parameters of ``--rig`` (default: the reference rig)."""
    from hil.plant.params import load_rig

    return load_rig(path)


def run_provenance(prog: str, argv: Sequence[str], args: argparse.Namespace) -> dict[str, Any]:
    """The provenance of a cycle command's outputs: the rig file (``--rig`` or the reference
    rig), the controller file (the reference set), a ``--cycle`` CSV, the command line."""
    from eha_ctrl.params import default_params_path
    from eha_ctrl.provenance import provenance
    from hil.plant.params import default_rig_path

    files: dict[str, Path] = {"rig": args.rig if args.rig is not None else default_rig_path(),
                              "controller": default_params_path()}
    cycle = getattr(args, "cycle", None)
    if cycle is not None and Path(cycle).is_file():
        files["cycle"] = Path(cycle)
    return provenance(files, [*prog.split(), *argv])


def write_outputs(out: Path, stem: str, md: str, data: dict[str, Any], fig: Any,
                  provenance: dict[str, Any] | None = None) -> None:
    """``out/STEM.png``, ``.md`` and ``.json`` (``data`` made JSON-safe by :func:`plain`);
    ``provenance`` (:func:`run_provenance`) goes into the JSON's ``provenance`` key and
    below the Markdown's title."""
    from eha_ctrl.paramfile import write_atomic
    from eha_ctrl.provenance import markdown
    from hil.plant.plots import save_figure

    if provenance is not None:
        data = {**data, "provenance": provenance}
        title, _, rest = md.partition("\n\n")
        md = f"{title}\n\n{markdown(provenance)}\n{rest}"
    out.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out / f"{stem}.png")
    write_atomic(out / f"{stem}.md", md)
    write_atomic(out / f"{stem}.json", json.dumps(plain(data), indent=2, allow_nan=False)
                 + "\n")


def plain(obj: Any) -> Any:
    """JSON-safe copy: non-finite floats become null, tuples lists, numpy scalars Python."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def finite(x: float) -> float | None:
    """``x``, or None if it is not finite."""
    return None if not math.isfinite(x) else x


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


def cycle_options(ap: argparse.ArgumentParser) -> None:
    """``--cycle``, ``--scaling``, ``--mode``, ``--p-acc0`` of the commands that run a cycle."""
    ap.add_argument("--cycle", default="1.8t_dig_dump_arm",
                    help="shipped cycle name or a CSV file (t [s], x [m], F [N] | p_load [Pa])")
    ap.add_argument("--scaling", default="fit", help="CSV files: 'fit' (four-step scaling "
                    "onto the rig) or 'none' (already sized for it)")
    ap.add_argument("--mode", default="closed", help="'closed' (controller with position "
                    "loop) or 'open' (valve sequencing, no feedback)")
    ap.add_argument("--p-acc0", type=float, default=3.0e5, help="initial accumulator "
                    "pressure [Pa abs]")


def check_mode(mode: str) -> Any:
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


def floats(opt: str, text: str | None, default: Sequence[float], lo: float,
           hi: float) -> tuple[float, ...]:
    """Option ``opt``'s comma-separated numbers, each in [lo, hi] (``default`` if not given)."""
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


def sweep_all(fn: Callable[[dict[str, Any]], dict[str, Any]], cases: list[dict[str, Any]],
              args: argparse.Namespace, desc: str,
              where: Callable[[dict[str, Any]], str]) -> list[dict[str, Any]]:
    """``fn`` over ``cases`` as ``--scheduler``/``--workers``/``--no-progress`` say; the first
    result with an ``error`` (named by ``where(result)``) raises :class:`EhaError`."""
    from hil.harness.sweep import sweep

    res = sweep(fn, cases, scheduler=args.scheduler, workers=args.workers,
                progress=not args.no_progress, desc=desc)
    failed = [r for r in res if r["error"]]
    if failed:
        raise EhaError(f"{where(failed[0])}: expected the run to finish, but got "
                       f"{failed[0]['error']}")
    return res
