"""The FMU slave of the simulated rig (built by ``python -m hil fmu OUT.fmu``).

:class:`EhaPlant` advances :class:`hil.plant.Plant` through its step API, one control
period (1 ms) per step: a communication step of n periods runs n plant periods on the
commands set before it (held over the step, a zero-order hold as on the bus), and the
outputs after it are the sensor values at its end. A step that is not a whole number of
periods fails. Initialisation ends with the plant's first period on the inputs set then (by
default the inverter enabled at zero speed and the rig force at its input), so that the
outputs at the start time are a measurement, as in :func:`hil.harness.closed_loop.run`.

Inputs are the controller's commands and the host's rig force request, outputs the sensor
nodes' and drives' signals, named as in the DBC (``can_db/eha.dbc``), in SI units with the
DBC's unit for display. Every scalar of the rig file (the one given to ``python -m hil fmu
--rig``, carried in the FMU) is a parameter named by its dotted key; the initial conditions
(``initial.*``), the sensor-noise seed and the period are parameters too. Every command
arrives fresh each period (no command timeouts) and no device fault is injected.

This module needs the extra ``fmu`` (pythonfmu); docs/fmu.md lists the variables.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from eha_ctrl.fmi import PeriodSlave
from eha_ctrl.io.codec import Codec
from eha_ctrl.types import HOLD_TORQUE_LIMIT
from firmware_model import slots as L
from hil.plant import Plant, load_rig

__all__ = ["COMMAND_INPUTS", "EhaPlant", "RIG_RESOURCE", "SENSOR_OUTPUTS"]

RIG_RESOURCE = "rig.toml"

#: inputs: DBC signal -> (command slot, Python type, start value)
COMMAND_INPUTS: dict[str, tuple[int, type, Any]] = {
    "InvCmd_SpeedReq": (L.C_SPEED, float, 0.0),
    "InvCmd_TorqueLimit": (L.C_TORQUE_LIMIT, float, HOLD_TORQUE_LIMIT),
    "InvCmd_Enable": (L.C_ENABLE, bool, True),
    "ValveCmd_LhPist": (L.C_I_LHP, float, 0.0),
    "ValveCmd_LhRod": (L.C_I_LHR, float, 0.0),
    "ValveCmd_DiffPist": (L.C_DIFF_PIST, bool, False),
    "ValveCmd_DiffRod": (L.C_DIFF_ROD, bool, False),
    "RigForce_Force": (L.C_FORCE, float, 0.0),
}
#: outputs: DBC signal -> (sensor slot, Python type)
SENSOR_OUTPUTS: dict[str, tuple[int, type]] = {
    "Press_Pist": (L.M_P_PIST, float), "Press_Rod": (L.M_P_ROD, float),
    "Press_A": (L.M_P_A, float), "Press_B": (L.M_P_B, float), "Press_Acc": (L.M_P_ACC, float),
    "Motion_RodPosition": (L.M_X, float), "Motion_Force": (L.M_F_LC, float),
    "InvSt_Speed": (L.M_SPEED, float), "InvSt_Torque": (L.M_TORQUE, float),
    "InvSt_DcVoltage": (L.M_U_DC, float), "InvSt_DcCurrent": (L.M_I_DC, float),
    "InvSt_State": (L.M_INV_STATE, int),
    "ValveSt_LhPistCurrent": (L.M_I_LHP, float), "ValveSt_LhRodCurrent": (L.M_I_LHR, float),
    "ValveSt_DiffPistFb": (L.M_DIFF_PIST, bool), "ValveSt_DiffRodFb": (L.M_DIFF_ROD, bool),
}
#: coil faults the valve driver detects: DBC signal -> bit of the sensor slot M_VALVE_FAULT
FAULT_OUTPUTS = {"ValveSt_FltLhPistOpen": L.FAULT_LHP_OPEN, "ValveSt_FltLhRodOpen":
                 L.FAULT_LHR_OPEN, "ValveSt_FltDiffPistOpen": L.FAULT_DP_OPEN,
                 "ValveSt_FltDiffRodOpen": L.FAULT_DR_OPEN}
#: the true rod position and velocity (no sensor model): name -> (state slot, unit)
TRUE_OUTPUTS = {"true.x": (L.X, "m"), "true.v": (L.V, "m/s")}
#: parameters beyond the rig file: name -> (type, unit, start, description)
EXTRA_PARAMETERS: dict[str, tuple[type, str, Any, str]] = {
    "period": (float, "s", 1e-3, "plant period (commands held over it)"),
    "initial.x0": (float, "m", 0.05, "initial rod position"),
    "initial.force0": (float, "N", 0.0, "initial rig force (+ pulling the rod out)"),
    "initial.p_acc0": (float, "Pa", 3.0e5, "initial accumulator pressure (abs)"),
    "seed": (int, "-", 0, "seed of the sensor noise"),
}


class EhaPlant(PeriodSlave):
    """The simulated rig, one ``Plant.step`` per period (see module doc)."""

    author = "eha-ctrl"
    description = ("EHA simulated rig: inverter, valve and rig force commands in, sensor and "
                   "drive signals out (SI units, DBC signal names)")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.rig = load_rig(self.resource(RIG_RESOURCE))
        self.codec = Codec()
        self.plant: Plant | None = None
        self.cmd = np.zeros(L.NC)
        for sig, (_, kind, start) in COMMAND_INPUTS.items():
            self._signal(sig, kind, "input", start)
        for sig, (_, kind) in SENSOR_OUTPUTS.items():
            self._signal(sig, kind, "output", kind(0))
        for sig in FAULT_OUTPUTS:
            self._signal(sig, bool, "output", False)
        for name, (_, unit) in TRUE_OUTPUTS.items():
            self.add(name, float, "output", 0.0, unit=unit, variability="continuous",
                     description="true value (no sensor model)")
        for name, (kind, unit, start, desc) in EXTRA_PARAMETERS.items():
            self.add(name, kind, "parameter", start, unit=unit, description=desc)
        self.add_parameters(self.rig)

    def _signal(self, name: str, kind: type, causality: str, start: Any) -> None:
        info = self.codec.signals[name]
        desc = f"{info.message}.{name}"
        if kind is float:
            raw = next(s for s in self.codec.message(info.message).signals if s.name == name)
            self.add(name, float, causality, float(start), unit=info.unit,
                     display=(raw.unit or info.unit, 1.0 / info.factor),
                     variability="continuous", description=desc)
        else:
            self.add(name, kind, causality, start, description=desc)

    # ------------------------------------------------------------------ FMI
    def exit_initialization_mode(self) -> None:
        """Apply and validate the parameters; run the first period on the inputs."""
        v = self.values
        rig = self.parameters(self.rig, source="FMU parameters")
        self.period = float(v["period"])
        self.plant = Plant(rig, period=self.period, x0=float(v["initial.x0"]),
                           force0=float(v["initial.force0"]),
                           p_acc0=float(v["initial.p_acc0"]), seed=int(v["seed"]))
        self.cmd = np.zeros(L.NC)
        self.cmd[L.C_VALID] = 1.0
        self.cmd[L.C_VALID_VALVES] = 1.0
        self._advance(1)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Run the whole periods of ``step_size`` [s] on the commands held."""
        n = self.periods(step_size)
        if n == 0:
            return False
        self._advance(n)
        return True

    def _advance(self, n: int) -> None:
        plant = self.plant
        if plant is None:
            raise RuntimeError("EhaPlant: expected initialisation before the first step")
        v, cmd = self.values, self.cmd
        for sig, (slot, kind, _) in COMMAND_INPUTS.items():
            x = v[sig]
            cmd[slot] = (1.0 if x else 0.0) if kind is bool else float(x)
        m = plant.meas
        for _ in range(n):
            m = plant.step(cmd)
        for sig, (slot, kind) in SENSOR_OUTPUTS.items():
            x = float(m[slot])
            v[sig] = x if kind is float else (int(x) if kind is int else x > 0.5)
        bits = int(m[L.M_VALVE_FAULT])
        for sig, bit in FAULT_OUTPUTS.items():
            v[sig] = bits & bit != 0
        for name, (slot, _) in TRUE_OUTPUTS.items():
            v[name] = float(plant.y[slot])
