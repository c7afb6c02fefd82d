"""The controller and plant FMUs, built once per test session (needs the extra ``fmu``)."""

from __future__ import annotations

from pathlib import Path

import pytest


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
