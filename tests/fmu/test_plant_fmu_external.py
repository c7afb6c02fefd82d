"""A co-simulation FMU as the plant behind the Plant step interface, with a mapping file:
the project's own plant FMU reproduces the in-process closed loop; bad mappings are named."""

from __future__ import annotations

import pytest

from .common import REASON

pytest.importorskip("pythonfmu", reason=REASON)
pytest.importorskip("fmpy", reason=REASON)

from pathlib import Path

import numpy as np
import pytest

from eha_ctrl.controller import Controller
from eha_ctrl.errors import ParamError
from eha_ctrl.fmi_host import FmuLoadError
from eha_ctrl.types import Request
from firmware_model import slots as L
from hil.harness.closed_loop import run, sensors_of
from hil.plant import Command as PlantCommand
from hil.plant_fmu.external import FmuPlant, load_plant_map
from hil.suite.cases import load_suite

from .common import CASE

MAP = Path(__file__).resolve().parents[2] / "hil" / "data" / "plant_fmu_map.toml"
PERIODS = 700  # rest and the ramp into Q1


def test_the_own_plant_fmu_behind_the_step_interface_is_the_closed_loop(
        plant_fmu: Path, tmp_path: Path) -> None:
    case = load_suite().case(CASE)
    f0 = case.force(0.0)
    text = MAP.read_text() + f'"initial.x0" = {case.spec.x0!r}\n"initial.force0" = {f0!r}\n'
    (tmp_path / "map.toml").write_text(text)
    plant = FmuPlant(plant_fmu, tmp_path / "map.toml", start={"RigForce_Force": f0})
    ctl = Controller()
    st = ctl.initial_state()
    cmd = PlantCommand(enable=True, force=f0).to_array()
    # closed_loop's first period before the controller's first step: the FMU ran it in
    # initialisation (first_period_at_init), so this step only returns its outputs
    m = plant.step(cmd).copy()
    meas = np.zeros((PERIODS, L.NM))
    try:
        for k in range(PERIODS):
            t = k * 1e-3
            st, c, _, _ = ctl.step(st, sensors_of(m), Request(case.velocity(t)))
            cmd[[L.C_SPEED, L.C_ENABLE, L.C_TORQUE_LIMIT, L.C_I_LHP, L.C_I_LHR, L.C_DIFF_PIST,
                 L.C_DIFF_ROD]] = [c.speed, c.enable, c.torque_limit, c.i_lh_pist, c.i_lh_rod,
                                   c.diff_pist, c.diff_rod]
            cmd[L.C_FORCE] = case.force(t)
            m = plant.step(cmd)
            meas[k] = m
    finally:
        plant.close()
    ref = run(case.velocity, case.force, PERIODS * 1e-3, x0=case.spec.x0)
    mapped = [L.MEAS_NAMES.index(n) for n in ("p_pist", "p_rod", "p_A", "p_B", "p_acc", "x",
                                              "speed", "torque", "f_lc", "inverter_state")]
    np.testing.assert_array_equal(meas[:, mapped], ref.meas[:, mapped])


def test_a_variable_the_fmu_lacks_is_named(plant_fmu: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(MAP.read_text().replace('"Press_Rod"', '"Press_Rodd"'))
    with pytest.raises(FmuLoadError, match="expected a variable of the FMU, but got 'Press_Rodd'"):
        FmuPlant(plant_fmu, bad)


def test_a_variable_of_another_unit_or_causality_is_named(plant_fmu: Path,
                                                          tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(MAP.read_text().replace('p_rod = "Press_Rod"', 'p_rod = "Motion_Force"'))
    with pytest.raises(FmuLoadError, match="'Motion_Force' for 'p_rod': expected unit Pa, "
                       "but got N"):
        FmuPlant(plant_fmu, bad)
    bad.write_text(MAP.read_text().replace('speed = "InvCmd_SpeedReq"', 'speed = "InvSt_Speed"'))
    with pytest.raises(FmuLoadError, match="'InvSt_Speed': expected causality input, but got "
                       "output"):
        FmuPlant(plant_fmu, bad)


def test_a_missing_or_unknown_key_of_the_mapping_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(MAP.read_text().replace('p_acc = "Press_Acc"', ''))
    with pytest.raises(ParamError, match="missing key 'outputs.p_acc'"):
        load_plant_map(bad)
    bad.write_text(MAP.read_text().replace('p_acc =', 'p_accu ='))
    with pytest.raises(ParamError, match="unknown key 'outputs.p_accu'"):
        load_plant_map(bad)
    assert load_plant_map(MAP).inputs.force == "RigForce_Force"
