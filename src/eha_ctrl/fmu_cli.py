"""``eha-ctrl fmu OUT.fmu [--params controller.toml]``: build the controller FMU.

The FMU is FMI 2.0 co-simulation, built with pythonfmu (:mod:`eha_ctrl.fmu`, docs/fmu.md).
Without the optional packages of the extra ``fmu`` the command ends with one line naming
the extra and exit status 2; a bad parameter file likewise, and nothing is written.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from eha_ctrl.errors import MissingDependencyError

__all__ = ["add_parser", "fmu_main", "require_fmu_extra"]


def require_fmu_extra(what: str) -> None:
    """Raise MissingDependencyError naming the extra ``fmu`` unless pythonfmu and fmpy
    are installed."""
    missing = [m for m in ("pythonfmu", "fmpy") if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingDependencyError(
            f"{what}: needs the optional package{'s' if len(missing) > 1 else ''} "
            f"{' and '.join(missing)}: pip install 'eha-ctrl[fmu]'")


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Register ``fmu`` on the command line's subcommands."""
    p = sub.add_parser("fmu", help="build the controller as an FMI 2.0 co-simulation FMU")
    p.add_argument("out", type=Path, help="the FMU file to write (.fmu)")
    p.add_argument("--params", type=Path, help="controller parameter file (default: the "
                   "shipped reference set); its scalars become the FMU's parameters")


def fmu_main(args: argparse.Namespace) -> int:
    """Build the FMU; EhaError on a missing extra or a bad parameter file."""
    require_fmu_extra("eha-ctrl fmu")
    from eha_ctrl.fmu import build

    out = build(args.out, args.params)
    print(f"wrote {out}")
    return 0
