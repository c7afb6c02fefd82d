"""The controller FMU: fmpy's validation, its variables, and its commands bit-identical to
``Controller.step`` against the in-process plant over a suite case."""

from __future__ import annotations

import pytest

from .common import REASON

pytest.importorskip("pythonfmu", reason=REASON)
pytest.importorskip("fmpy", reason=REASON)

import doctest
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from eha_ctrl.fmi_host import FmuInstance, FmuLoadError
from eha_ctrl.io.codec import Codec
from eha_ctrl.paramfile import flatten
from eha_ctrl.params import load_params
from firmware_model import slots as L
from hil.harness.closed_loop import run, sensors_of
from hil.plant import Command as PlantCommand
from hil.plant import Plant
from hil.suite.cases import load_suite

from .common import CASE, PERIODS

#: controller output -> plant command slot
SLOTS = {"InvCmd_SpeedReq": L.C_SPEED, "InvCmd_TorqueLimit": L.C_TORQUE_LIMIT,
         "InvCmd_Enable": L.C_ENABLE, "ValveCmd_LhPist": L.C_I_LHP, "ValveCmd_LhRod": L.C_I_LHR,
         "ValveCmd_DiffPist": L.C_DIFF_PIST, "ValveCmd_DiffRod": L.C_DIFF_ROD}


def _variables(fmu: Path) -> dict[str, ET.Element]:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return {v.attrib["name"]: v for v in root.iter("ScalarVariable")}


def test_fmpy_validation_passes(controller_fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(controller_fmu)) == []


def test_signals_carry_the_dbc_name_si_unit_and_dbc_display_unit(controller_fmu: Path) -> None:
    from eha_ctrl.fmu import INPUTS, OUTPUTS

    codec, vs = Codec(), _variables(controller_fmu)
    for name in (*INPUTS, *OUTPUTS):
        assert name in vs, name
        real = vs[name].find("Real")
        if name in codec.signals and real is not None:
            info = codec.signals[name]
            assert real.get("unit", "-") == info.unit, name
    p = vs["Press_Pist"].find("Real")
    assert p is not None and (p.get("unit"), p.get("displayUnit")) == ("Pa", "bar")
    assert vs["InvCmd_SpeedReq"].find("Real").get("displayUnit") == "rpm"  # type: ignore[union-attr]
    assert vs["Press_Pist"].get("causality") == "input"
    assert vs["InvCmd_SpeedReq"].get("causality") == "output"


def test_every_scalar_of_the_parameter_file_is_a_parameter(controller_fmu: Path) -> None:
    vs = _variables(controller_fmu)
    for key, value in flatten(load_params()).items():
        if isinstance(value, float):
            v = vs[key]
            assert v.get("causality") == "parameter" and v.get("variability") == "fixed"
            assert float(v.find("Real").get("start")) == value, key  # type: ignore[union-attr,arg-type]
        elif isinstance(value, tuple) and all(isinstance(x, float) for x in value):
            assert [float(vs[f"{key}[{i + 1}]"].find("Real").get("start"))  # type: ignore[union-attr,arg-type]
                    for i in range(len(value))] == list(value)


def test_commands_are_bit_identical_to_the_in_process_controller(controller_fmu: Path) -> None:
    case = load_suite().case(CASE)
    ref = run(case.velocity, case.force, PERIODS * 1e-3, x0=case.spec.x0)
    plant = Plant(None, period=1e-3, x0=case.spec.x0, force0=case.force(0.0))
    cmd = PlantCommand(enable=True, force=case.force(0.0)).to_array()
    m = plant.step(cmd).copy()
    cmds = np.zeros((PERIODS, L.NC))
    with FmuInstance(controller_fmu) as ctl:
        for k in range(PERIODS):
            t = k * 1e-3
            s = sensors_of(m)
            ctl.set({"Press_Pist": s.p_pist, "Press_Rod": s.p_rod, "Press_A": s.p_a,
                     "Press_B": s.p_b, "Press_Acc": s.p_acc, "Motion_RodPosition": s.x,
                     "InvSt_Speed": s.speed, "InvSt_Torque": s.torque,
                     "InvSt_State": s.inverter_state, "ValveSt_DiffPistFb": s.diff_pist_fb,
                     "ValveSt_DiffRodFb": s.diff_rod_fb,
                     "ValveSt_FltLhPistOpen": s.valve_fault, "MotReq_Velocity": case.velocity(t)})
            ctl.step(1e-3)
            out = ctl.get(list(SLOTS))
            for name, slot in SLOTS.items():
                cmd[slot] = float(out[name])
            cmd[L.C_FORCE] = case.force(t)
            m = plant.step(cmd)
            cmds[k] = cmd
        with pytest.raises(FmuLoadError, match="expected a variable of the FMU, but got 'x'"):
            ctl.set({"x": 1.0})
        with pytest.raises(Exception, match="fmi2DoStep"):  # not a whole number of periods
            ctl.step(0.0015)
    assert len(ref.t) == PERIODS and not ref.error
    assert set(ref.status_of("live")) >= {1.0, 4.0}  # the reversal Q1 -> Q4 ran
    np.testing.assert_array_equal(cmds, ref.cmd)  # bit for bit


def test_a_step_of_whole_periods_holds_the_inputs() -> None:
    from eha_ctrl.fmu import EhaController

    inputs = {"Press_Pist": 35e5, "Press_Rod": 3e5, "Press_A": 3e5, "Press_B": 3e5,
              "Press_Acc": 3e5, "Motion_RodPosition": 0.1, "MotReq_Velocity": 0.05}
    a, b = (EhaController(instance_name=n, resources=None) for n in "ab")
    for s in (a, b):
        s.values.update(inputs)
        s.exit_initialization_mode()
    assert a.do_step(0.0, 0.005)
    for k in range(5):
        assert b.do_step(k * 1e-3, 1e-3)
    assert a.values == b.values and a.steps == b.steps == 5
    assert a.values["status.requested"] == 1
    assert not a.do_step(0.005, 0.0015)  # fmi2Discard: not a whole number of periods
    assert "whole multiple of the period 0.001 s, but got 0.0015" in a.log_queue[-1].msg


def test_a_parameter_set_by_its_key_reaches_the_controller() -> None:
    from eha_ctrl.fmu import EhaController

    slave = EhaController(instance_name="test", resources=None)
    assert slave.parameters(slave.base) is slave.base  # unchanged: the very same set
    slave.set_real([next(v.value_reference for v in slave.vars.values()
                         if v.name == "sync.speed_lead_gain[2]")], [0.5])
    slave.values["quadrant.ext_enter_q2"] = -12e5
    p = slave.parameters(slave.base)
    assert p.quadrant.ext_enter_q2 == -12e5
    assert p.sync.speed_lead_gain == (slave.base.sync.speed_lead_gain[0], 0.5,
                                      *slave.base.sync.speed_lead_gain[2:])
    slave.values["quadrant.ext_enter_q2"] = 1e9
    with pytest.raises(ValueError, match=r"key 'quadrant.ext_enter_q2' \[Pa\]: expected"):
        slave.parameters(slave.base)


def test_request_maps_as_on_the_bus() -> None:
    from eha_ctrl.fmu import EhaController

    slave = EhaController(instance_name="test", resources=None)
    v = slave.values
    v.update({"MotReq_Enable": False, "MotReq_Velocity": 0.1})
    assert slave.request().v == 0.0
    v.update({"MotReq_Enable": True, "MotReq_Mode": True, "MotReq_Position": 0.2})
    r = slave.request()
    assert (r.v, r.x_ref) == (0.1, 0.2)
    v["MotReq_Mode"] = False
    assert math.isnan(slave.request().x_ref)


def test_status_fault_bits_are_those_of_the_bus_loop() -> None:
    from eha_ctrl import loop
    from eha_ctrl.fmu import FAULT_SIGNALS

    assert dict(FAULT_SIGNALS) == dict(loop.FAULT_SIGNALS)


def test_docstring_examples() -> None:
    from eha_ctrl import fmi, fmi_units

    for mod in (fmi, fmi_units):
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
        assert res.attempted > 0 and res.failed == 0


def test_the_command_without_the_extra_names_it(tmp_path: Path) -> None:
    code = ("import importlib.util, sys\n"
            "real = importlib.util.find_spec\n"
            "importlib.util.find_spec = lambda n, *a: None if n == 'pythonfmu' else real(n, *a)\n"
            "from eha_ctrl.cli import main\n"
            f"sys.exit(main(['fmu', {str(tmp_path / 'x.fmu')!r}]))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "pythonfmu" in res.stderr and "eha-ctrl[fmu]" in res.stderr
    assert not (tmp_path / "x.fmu").exists()


def test_instances_side_by_side_and_one_after_another(controller_fmu: Path) -> None:
    inputs = {"Press_Pist": 35e5, "Press_Rod": 3e5, "Press_A": 3e5, "Press_B": 3e5,
              "Press_Acc": 3e5, "Motion_RodPosition": 0.1, "MotReq_Velocity": 0.05}
    outs = ["InvCmd_SpeedReq", "ValveCmd_LhPist", "CtrlSt_SyncPhase", "status.requested"]
    for _ in range(2):
        with FmuInstance(controller_fmu, name="a", inputs=inputs) as a, \
                FmuInstance(controller_fmu, name="b", inputs=inputs) as b:
            a.step(0.005)
            for _ in range(5):
                b.step(1e-3)
            assert a.get(outs) == b.get(outs)
            assert a.get(["status.requested"])["status.requested"] == 1
