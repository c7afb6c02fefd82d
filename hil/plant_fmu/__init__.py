"""The simulated rig as an FMI 2.0 co-simulation FMU: ``python -m hil fmu OUT.fmu``.

The slave class is :class:`hil.plant_fmu.slave.EhaPlant` (needs the extra ``fmu``:
pythonfmu, fmpy); this module builds the FMU and is the command, which without the extra
ends with one line naming it (exit status 2). docs/fmu.md lists the variables.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from eha_ctrl.fmu_cli import require_fmu_extra
from hil.plant import load_rig
from hil.plant.params import default_rig_path

__all__ = ["build", "fmu_main"]

PROG = "python -m hil fmu"


def build(out: Path, rig: Path | None = None) -> Path:
    """Build the plant FMU ``out`` with the rig file ``rig`` (validated first; the
    reference rig if None)."""
    require_fmu_extra(PROG)
    load_rig(rig)
    from eha_ctrl.fmi import build_fmu
    from hil.plant_fmu.slave import RIG_RESOURCE, EhaPlant

    return build_fmu(EhaPlant, out, {RIG_RESOURCE: rig if rig is not None
                                     else default_rig_path()})


def fmu_main(argv: list[str]) -> int:
    """``python -m hil fmu OUT.fmu [--rig rig.toml]``."""
    ap = argparse.ArgumentParser(prog=PROG, description="Build the simulated rig as an FMI "
                                 "2.0 co-simulation FMU (docs/fmu.md).")
    ap.add_argument("out", type=Path, help="the FMU file to write (.fmu)")
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference "
                    "rig); its scalars become the FMU's parameters")
    args = ap.parse_args(argv)
    print(f"wrote {build(args.out, args.rig)}")
    return 0
