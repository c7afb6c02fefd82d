"""The controller and plant FMUs, built once per test session (needs the extra ``fmu``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

MISSING = [m for m in ("pythonfmu", "fmpy") if importlib.util.find_spec(m) is None]
if MISSING:
    pytest.skip(f"the FMU tests need the extra 'fmu' ({', '.join(MISSING)} not installed)",
                allow_module_level=True)

#: the suite case both FMUs are checked on (a velocity reversal Q1 -> Q4 at -30 kN) and
#: its periods: rest, ramp, hold and the reversal
CASE = "vr_F-30kN_v+100"
PERIODS = 1900


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmu")


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir: Path) -> Path:
    from eha_ctrl.fmu import build

    return build(fmu_dir / "EhaController.fmu")


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir: Path) -> Path:
    from hil.plant_fmu import build

    return build(fmu_dir / "EhaPlant.fmu")
