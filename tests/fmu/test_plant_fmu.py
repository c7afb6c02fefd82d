"""The plant FMU: fmpy's validation, the in-process closed loop reproduced with the plant
FMU behind the in-process controller, and the example co-simulation of both FMUs."""

from __future__ import annotations

import pytest

from .common import REASON

pytest.importorskip("pythonfmu", reason=REASON)
pytest.importorskip("fmpy", reason=REASON)

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

from eha_ctrl.controller import Controller
from eha_ctrl.fmi_host import FmuInstance
from eha_ctrl.paramfile import flatten
from eha_ctrl.types import Request, Sensors
from firmware_model import slots as L
from hil.harness.closed_loop import run
from hil.plant import load_rig
from hil.suite.cases import load_suite

from .common import CASE, PERIODS

ROOT = Path(__file__).resolve().parents[2]
#: sensor channel -> plant output
CHANNELS = {L.M_P_PIST: "Press_Pist", L.M_P_ROD: "Press_Rod", L.M_P_A: "Press_A",
            L.M_P_B: "Press_B", L.M_P_ACC: "Press_Acc", L.M_X: "Motion_RodPosition",
            L.M_F_LC: "Motion_Force", L.M_SPEED: "InvSt_Speed", L.M_TORQUE: "InvSt_Torque",
            L.M_U_DC: "InvSt_DcVoltage", L.M_I_DC: "InvSt_DcCurrent",
            L.M_I_LHP: "ValveSt_LhPistCurrent", L.M_I_LHR: "ValveSt_LhRodCurrent",
            L.M_DIFF_PIST: "ValveSt_DiffPistFb", L.M_DIFF_ROD: "ValveSt_DiffRodFb",
            L.M_INV_STATE: "InvSt_State"}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest deviation relative to the channel's scale (1 for a channel at zero)."""
    scale = np.maximum(np.abs(b).max(axis=0), 1.0)
    return float((np.abs(a - b) / scale).max())


def test_fmpy_validation_passes(plant_fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(plant_fmu)) == []


def test_every_scalar_of_the_rig_file_is_a_parameter(plant_fmu: Path) -> None:
    with zipfile.ZipFile(plant_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    names = {v.attrib["name"]: v.attrib.get("causality") for v in root.iter("ScalarVariable")}
    for key, value in flatten(load_rig()).items():
        if isinstance(value, int | float):
            assert names.get(key) == "parameter", key
    for name in ("initial.x0", "initial.force0", "initial.p_acc0", "seed", "period"):
        assert names[name] == "parameter"


def test_the_plant_fmu_reproduces_the_in_process_closed_loop(plant_fmu: Path) -> None:
    case = load_suite().case(CASE)
    ref = run(case.velocity, case.force, PERIODS * 1e-3, x0=case.spec.x0)
    ctl = Controller()
    st = ctl.initial_state()
    meas = np.zeros((PERIODS, len(CHANNELS)))
    f0 = case.force(0.0)
    with FmuInstance(plant_fmu, parameters={"initial.x0": case.spec.x0, "initial.force0": f0},
                     inputs={"RigForce_Force": f0}) as rig:
        names = list(CHANNELS.values())
        for k in range(PERIODS):
            t = k * 1e-3
            m = rig.get(names)
            sens = Sensors(m["Press_Pist"], m["Press_Rod"], m["Press_A"], m["Press_B"],
                           m["Press_Acc"], m["Motion_RodPosition"], m["InvSt_Speed"],
                           m["InvSt_Torque"], int(m["InvSt_State"]), m["ValveSt_DiffPistFb"],
                           m["ValveSt_DiffRodFb"], False)
            st, c, _, _ = ctl.step(st, sens, Request(case.velocity(t)))
            rig.set({"InvCmd_SpeedReq": c.speed, "InvCmd_TorqueLimit": c.torque_limit,
                     "InvCmd_Enable": c.enable, "ValveCmd_LhPist": c.i_lh_pist,
                     "ValveCmd_LhRod": c.i_lh_rod, "ValveCmd_DiffPist": c.diff_pist,
                     "ValveCmd_DiffRod": c.diff_rod, "RigForce_Force": case.force(t)})
            rig.step(1e-3)
            out = rig.get(names)
            meas[k] = [float(out[n]) for n in names]
    want = ref.meas[:, list(CHANNELS)]
    assert set(ref.status_of("live")) >= {1.0, 4.0}
    assert _rel(meas, want) <= 1e-9


def test_the_example_cosimulation_of_both_fmus_is_the_closed_loop(
        controller_fmu: Path, plant_fmu: Path, tmp_path: Path) -> None:
    out = tmp_path / "cosim.npz"
    duration = 0.8  # rest and the ramp into Q1
    res = subprocess.run([sys.executable, str(ROOT / "docs" / "examples" / "fmu_cosim.py"),
                          str(controller_fmu), str(plant_fmu), "--case", CASE,
                          "--duration", str(duration), "--npz", str(out)],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"{CASE}: 800 steps" in res.stdout
    got = np.load(out)
    case = load_suite().case(CASE)
    ref = run(case.velocity, case.force, duration, x0=case.spec.x0)
    # the controller saw the measurement before each step: row k of got is ref's k-1
    want = np.vstack([ref.meas[:1] * 0, ref.meas[:-1]])[1:, [L.M_P_PIST, L.M_X]]
    have = np.column_stack([got["Press_Pist"], got["Motion_RodPosition"]])[1:]
    assert _rel(have, want) <= 1e-9
    np.testing.assert_array_equal(got["InvCmd_SpeedReq"], ref.cmd[:, L.C_SPEED])


def test_the_commands_refuse_a_bad_parameter_file_writing_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "hil" / "data" / "rig.toml").read_text()
                   .replace("[cylinder]", "[cylinder]\nbogus = 1.0", 1))
    for cmd in ([sys.executable, "-m", "hil", "fmu", str(tmp_path / "p.fmu"), "--rig", str(bad)],
                [sys.executable, "-m", "eha_ctrl.cli", "fmu", str(tmp_path / "c.fmu"),
                 "--params", str(bad)]):
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip().count("\n") == 0 and "unknown key" in res.stderr
    assert not list(tmp_path.glob("*.fmu"))


def test_the_host_loads_the_slaves_native_libraries_before_the_first_fmu_call(
        plant_fmu: Path) -> None:
    """scipy's BLAS/LAPACK (which numba loads when the plant's compiled code is typed) is
    in the host before fmi2Instantiate: loaded from inside the FMU's calls it corrupted the
    heap and aborted about one co-simulation process in ten at exit (eha_ctrl.fmi_host).
    The plant's own import does not need scipy."""
    code = ("import sys\n"
            "import hil.plant, hil.plant_fmu.slave\n"
            "assert 'scipy.linalg' not in sys.modules, 'the plant imported scipy'\n"
            "import fmpy.fmi2\n"
            "from eha_ctrl.fmi_host import FmuInstance\n"
            "seen = []\n"
            "real = fmpy.fmi2.FMU2Slave.instantiate\n"
            "def spy(self, *a, **k):\n"
            "    seen.append('scipy.linalg' in sys.modules)\n"
            "    return real(self, *a, **k)\n"
            "fmpy.fmi2.FMU2Slave.instantiate = spy\n"
            f"with FmuInstance({str(plant_fmu)!r}, name='plant') as rig:\n"
            "    rig.step(1e-3)\n"
            "print(seen)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip() == "[True]"
