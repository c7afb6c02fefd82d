"""The composed controller as an FMI 2.0 co-simulation FMU (``eha-ctrl fmu OUT.fmu``).

:class:`EhaController` steps :meth:`eha_ctrl.controller.Controller.step` once per control
period (1 ms): a communication step of n periods runs n steps on the inputs set before it,
and the outputs after it are the last step's command and status (read -> step -> write:
the command of a step acts in the plant's next period). A step that is not a whole number
of periods fails.

Variables are named as the DBC's signals (``can_db/eha.dbc``) and carry their values in SI
units, as the codec does at its API boundary (:mod:`eha_ctrl.io.codec`); the DBC's own unit
(bar, rpm, mm) is each variable's display unit. The host request maps to the controller's
request as on the bus (:meth:`eha_ctrl.loop.BusIO.request`); the status outputs are those
of ``CTRL_Status`` plus the controller's own status fields (``status.*``). Every scalar of
the parameter file (the one given to ``eha-ctrl fmu --params``, carried in the FMU) is an
FMU parameter named by its TOML key. Events are logged as FMI log messages.

This module needs the extra ``fmu`` (pythonfmu); docs/fmu.md lists the variables.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from eha_ctrl.controller import Controller, ControllerState
from eha_ctrl.fmi import PeriodSlave, build_fmu
from eha_ctrl.io.codec import Codec
from eha_ctrl.loop import FAULT_SIGNALS
from eha_ctrl.params import ControllerParams, default_params_path, load_params
from eha_ctrl.speed_sync import LIMIT_POWER, LIMIT_SPEED
from eha_ctrl.types import Command, Request, Sensors, Status

__all__ = ["EhaController", "INPUTS", "OUTPUTS", "build"]

PARAMS_RESOURCE = "controller.toml"

#: sensor inputs: DBC signal -> field of :class:`~eha_ctrl.types.Sensors` ("" = not used)
SENSOR_SIGNALS = (
    ("Press_Pist", "p_pist"), ("Press_Rod", "p_rod"), ("Press_A", "p_a"), ("Press_B", "p_b"),
    ("Press_Acc", "p_acc"), ("Motion_RodPosition", "x"), ("Motion_Force", ""),
    ("InvSt_Speed", "speed"), ("InvSt_Torque", "torque"), ("InvSt_State", "inverter_state"),
    ("ValveSt_DiffPistFb", "diff_pist_fb"), ("ValveSt_DiffRodFb", "diff_rod_fb"),
)
#: the valve driver's coil faults (any of them: ``Sensors.valve_fault``)
COIL_FAULTS = ("ValveSt_FltLhPistOpen", "ValveSt_FltLhPistShort", "ValveSt_FltLhRodOpen",
               "ValveSt_FltLhRodShort", "ValveSt_FltDiffPistOpen", "ValveSt_FltDiffPistShort",
               "ValveSt_FltDiffRodOpen", "ValveSt_FltDiffRodShort")
REQUEST_SIGNALS = ("MotReq_Mode", "MotReq_Enable", "MotReq_ResetHold", "MotReq_Velocity",
                   "MotReq_Position")
#: the age [s] of each input stream (0: fresh every period; not on the bus, where the
#: receive store measures them)
AGES = ("age_pressure", "age_position", "age_drive", "age_valves", "age_request")

#: command outputs: DBC signal -> field of :class:`~eha_ctrl.types.Command`
COMMAND_SIGNALS = (
    ("InvCmd_SpeedReq", "speed"), ("InvCmd_TorqueLimit", "torque_limit"),
    ("InvCmd_Enable", "enable"), ("ValveCmd_LhPist", "i_lh_pist"),
    ("ValveCmd_LhRod", "i_lh_rod"), ("ValveCmd_DiffPist", "diff_pist"),
    ("ValveCmd_DiffRod", "diff_rod"),
)
STATUS_SIGNALS = ("CtrlSt_Quadrant", "CtrlSt_Hold", "CtrlSt_SyncPhase", "CtrlSt_Mode",
                  "CtrlSt_LimSpeed", "CtrlSt_LimPower", *FAULT_SIGNALS, "CtrlSt_VelocityCmd")
#: the controller's own status beyond CTRL_Status: name -> (type, unit, description)
STATUS_EXTRA: dict[str, tuple[type, str, str]] = {
    "status.requested": (int, "-", "requested quadrant (0 NONE, 1..4 Q1..Q4)"),
    "status.faults": (int, "-", "fault bit set (eha_ctrl.types.Fault), active and latched"),
    "status.limits": (int, "-", "active limits (1 speed, 2 power)"),
    "status.p_load": (float, "Pa", "filtered load pressure p_pist - alpha*p_rod"),
    "status.throttle_engaged": (bool, "-", "active throttling in force"),
}
INPUTS = (*(s for s, _ in SENSOR_SIGNALS), *COIL_FAULTS, *REQUEST_SIGNALS, *AGES)
OUTPUTS = (*(s for s, _ in COMMAND_SIGNALS), *STATUS_SIGNALS, *STATUS_EXTRA)


def _kind(codec: Codec, signal: str) -> type:
    """float for a physical quantity, bool for a one-bit flag, int for the other
    dimensionless integers (states, counters)."""
    info = codec.signals[signal]
    if not info.is_integer or info.unit != "-":
        return float
    length = next(s.length for s in codec.message(info.message).signals if s.name == signal)
    return bool if length == 1 else int


class EhaController(PeriodSlave):
    """The EHA controller, one ``Controller.step`` per period (see module doc)."""

    author = "eha-ctrl"
    description = ("EHA four-quadrant controller: sensors and host request in, inverter and "
                   "valve commands and status out (SI units, DBC signal names)")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.base: ControllerParams = load_params(self.resource(PARAMS_RESOURCE))
        self.period = self.base.period
        self.codec = Codec()
        self.ctl = Controller(self.base)
        self.state: ControllerState = self.ctl.initial_state()
        self.steps = 0
        self._register()
        self.add_parameters(self.base)

    def _signal(self, name: str, causality: str, start: Any) -> None:
        info = self.codec.signals[name]
        kind = _kind(self.codec, name)
        desc = f"{info.message}.{name}"
        if kind is float:
            raw = next(s for s in self.codec.message(info.message).signals if s.name == name)
            display = (raw.unit or info.unit, 1.0 / info.factor)
            self.add(name, float, causality, float(start), unit=info.unit, display=display,
                     variability="continuous" if causality == "input" else "discrete",
                     description=desc)
        else:
            self.add(name, kind, causality, kind(start), description=desc)

    def _register(self) -> None:
        defaults = Sensors(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        for sig, field in SENSOR_SIGNALS:
            self._signal(sig, "input", getattr(defaults, field) if field else 0.0)
        for sig in COIL_FAULTS:
            self._signal(sig, "input", False)
        for sig in REQUEST_SIGNALS:
            self._signal(sig, "input", sig == "MotReq_Enable")
        for name in AGES:
            self.add(name, float, "input", 0.0, unit="s", variability="continuous",
                     description="age of the stream")
        hold = Command()
        for sig, field in COMMAND_SIGNALS:
            self._signal(sig, "output", getattr(hold, field))
        for sig in STATUS_SIGNALS:
            self._signal(sig, "output", 0)
        for name, (kind, unit, desc) in STATUS_EXTRA.items():
            self.add(name, kind, "output", kind(0), unit=unit, description=desc)

    # ------------------------------------------------------------------ FMI
    def exit_initialization_mode(self) -> None:
        """Apply and validate the parameters the importer set; start at rest."""
        params = self.parameters(self.base)
        self.ctl = Controller(params)
        self.period = params.period
        self.state = self.ctl.initial_state()
        self.steps = 0

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Run the whole periods of ``step_size`` [s] on the inputs held."""
        n = self.periods(step_size)
        if n == 0:
            return False
        sens, req = self.sensors(), self.request()
        st, ctl = self.state, self.ctl
        cmd, status = Command(), Status()
        for _ in range(n):
            st, cmd, status, events = ctl.step(st, sens, req)
            for e in events:
                self.log(f"t = {e.t:.3f} s {e.kind}: {e.detail}")
        self.state = st
        self.steps += n
        self.publish(cmd, status, req)
        return True

    # ------------------------------------------------------------------ mapping
    def sensors(self) -> Sensors:
        """The controller's inputs from the input variables."""
        v = self.values
        kw: dict[str, Any] = {f: v[s] for s, f in SENSOR_SIGNALS if f}
        kw["inverter_state"] = int(kw["inverter_state"])
        kw["diff_pist_fb"] = bool(kw["diff_pist_fb"])
        kw["diff_rod_fb"] = bool(kw["diff_rod_fb"])
        kw["valve_fault"] = any(bool(v[s]) for s in COIL_FAULTS)
        for name in AGES[:4]:
            kw[name] = v[name]
        return Sensors(**kw)

    def request(self) -> Request:
        """The host's request as the bus loop takes it: no enable, no motion."""
        v = self.values
        enable = bool(v["MotReq_Enable"])
        return Request(v=v["MotReq_Velocity"] if enable else 0.0,
                       x_ref=(v["MotReq_Position"] if bool(v["MotReq_Mode"]) and enable
                              else math.nan),
                       reset=bool(v["MotReq_ResetHold"]), age=v["age_request"])

    def publish(self, cmd: Command, status: Status, req: Request) -> None:
        """The output variables from one step's command and status."""
        v = self.values
        for sig, field in COMMAND_SIGNALS:
            v[sig] = getattr(cmd, field)
        v["CtrlSt_Quadrant"] = int(status.live)
        v["CtrlSt_Hold"] = bool(status.hold)
        v["CtrlSt_SyncPhase"] = int(status.phase) & 0xF
        v["CtrlSt_Mode"] = not math.isnan(req.x_ref)
        v["CtrlSt_LimSpeed"] = bool(status.limits & LIMIT_SPEED)
        v["CtrlSt_LimPower"] = bool(status.limits & LIMIT_POWER)
        for name, mask in FAULT_SIGNALS.items():
            v[name] = bool(status.faults & mask)
        v["CtrlSt_VelocityCmd"] = self.codec.clip("CtrlSt_VelocityCmd", status.v_req)
        v["status.requested"] = int(status.requested)
        v["status.faults"] = int(status.faults)
        v["status.limits"] = int(status.limits)
        v["status.p_load"] = float(status.p_load)
        v["status.throttle_engaged"] = bool(status.throttle_engaged)


def build(out: Path, params: Path | None = None) -> Path:
    """Build the controller FMU ``out`` with the parameter file ``params`` (validated
    first; the shipped reference set if None)."""
    load_params(params)
    src = params if params is not None else default_params_path()
    return build_fmu(EhaController, out, {PARAMS_RESOURCE: src})
