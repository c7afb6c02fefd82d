"""A plant FMU behind the rig's bus nodes and firmware models (``hil rig --plant-fmu``,
``replay --bus ... --plant-fmu``): the project's own plant FMU gives the built-in plant's
frames bit for bit; a mapping error stops the rig before it opens a bus and names the
variable."""

from __future__ import annotations

import pytest

from .common import REASON

pytest.importorskip("pythonfmu", reason=REASON)
pytest.importorskip("fmpy", reason=REASON)

import subprocess
import sys
from pathlib import Path

import numpy as np

from eha_ctrl.cli import make_step
from hil.harness.bus_runner import HostProfile
from hil.harness.direct import PlantSetup, run_direct
from hil.plant_fmu.external import DEFAULT_MAP

N = 600  # periods: rest, pre-pressurise, a move out under a pulling load


def profile() -> HostProfile:
    t = np.arange(N) * 1e-3
    v = np.where((t > 0.05) & (t < 0.45), 0.08, 0.0)
    return HostProfile(v=v, x=np.full(N, np.nan), force=np.full(N, -20e3))


def frames(setup: PlantSetup) -> list[tuple[int, bytes]]:
    plant = setup.make(0.1, -20e3)
    try:
        return [(m.arbitration_id, bytes(m.data))
                for m in run_direct(profile(), plant, make_step())]
    finally:
        setup.close(plant)


def test_the_own_plant_fmu_behind_the_rig_nodes_gives_the_same_frames(
        plant_fmu: Path) -> None:
    built_in = frames(PlantSetup())
    got = frames(PlantSetup(fmu=str(plant_fmu)))
    assert len(got) == len(built_in) > 5 * N
    assert got == built_in


def test_rig_with_a_bad_mapping_names_the_variable(plant_fmu: Path, tmp_path: Path) -> None:
    bad = tmp_path / "map.toml"
    bad.write_text(DEFAULT_MAP.read_text().replace('"Press_Acc"', '"Press_Accu"'))
    p = subprocess.run([sys.executable, "-m", "hil", "rig", "--interface", "virtual",
                        "--channel", "x", "--lockstep", "--plant-fmu", str(plant_fmu),
                        "--plant-map", str(bad)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "'Press_Accu'" in p.stderr and "rig ready" not in p.stdout


def test_replay_plant_fmu_needs_a_bus(plant_fmu: Path, tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "hil", "replay", "--cases", "vr_F-30kN_v+100",
                        "--plant-fmu", str(plant_fmu), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--plant-fmu: expected --bus" in p.stderr, p.stderr
    assert not (tmp_path / "out").exists()
