"""The project's own drive protocol (``eha.dbc``): the default inverter and valve backends.

The inverter gets ``CTRL_InverterCmd`` and answers ``INV_Status``, the valve driver gets
``CTRL_ValveCmd`` and answers ``VALVE_Status``; all four are frames of the project DBC on
the machine bus, so the feedback comes from the loop's shared receive store (with the age
of its last fresh frame) and the commands go through its transmitter (E2E counter and
CRC). :func:`inverter_command_signals` and :func:`valve_command_signals` are the one
encoding of the two command frames (the rig's recording tools use them too).
"""

from __future__ import annotations

import math

import can

from eha_ctrl.drives.base import DriveBackend, DriveFeedback, DriveIO, ValveFeedback
from eha_ctrl.io.codec import Codec
from eha_ctrl.types import Command


def inverter_command_signals(codec: Codec, cmd: Command) -> dict[str, float | int]:
    """The signals of CTRL_InverterCmd for one command, clipped to their DBC ranges."""
    return {"InvCmd_Enable": int(cmd.enable),
            "InvCmd_SpeedReq": codec.clip("InvCmd_SpeedReq", cmd.speed),
            "InvCmd_TorqueLimit": codec.clip("InvCmd_TorqueLimit", cmd.torque_limit)}


def valve_command_signals(codec: Codec, cmd: Command) -> dict[str, float | int]:
    """The signals of CTRL_ValveCmd for one command, clipped to their DBC ranges."""
    return {"ValveCmd_LhPist": codec.clip("ValveCmd_LhPist", cmd.i_lh_pist),
            "ValveCmd_LhRod": codec.clip("ValveCmd_LhRod", cmd.i_lh_rod),
            "ValveCmd_DiffPist": int(cmd.diff_pist),
            "ValveCmd_DiffRod": int(cmd.diff_rod)}


class OwnInverter(DriveBackend[DriveFeedback]):
    """The project's own DBC protocol for the inverter (CTRL_InverterCmd / INV_Status)."""

    def __init__(self, io: DriveIO) -> None:
        self.io = io

    def feed(self, msg: can.Message, now: float) -> bool:
        """Never the backend's: INV_Status goes through the shared receive store."""
        return False

    def feedback(self, now: float) -> DriveFeedback:
        """Speed [rad/s], torque [N*m] and state of the last fresh INV_Status, its age [s]."""
        st = self.io.rx.store
        age = st.age("InvSt_Speed", now)
        if age is None:
            return DriveFeedback()
        return DriveFeedback(speed=float(st.get("InvSt_Speed", now, math.inf) or 0.0),
                             torque=float(st.get("InvSt_Torque", now, math.inf) or 0.0),
                             state=int(st.get("InvSt_State", now, math.inf) or 0), age=age)

    def send(self, cmd: Command, now: float) -> None:
        """One CTRL_InverterCmd on the machine bus."""
        self.io.tx.send("CTRL_InverterCmd", inverter_command_signals(self.io.codec, cmd))


class OwnValves(DriveBackend[ValveFeedback]):
    """The project's own DBC protocol for the valve driver (CTRL_ValveCmd / VALVE_Status)."""

    def __init__(self, io: DriveIO) -> None:
        self.io = io
        # coil faults only (open/short circuit): the driver's E2E and timeout bits describe
        # the command link, which the supervisor already watches through the stream ages
        self._coil_faults = [n for n in io.fault_signals("VALVE_Status")
                             if n.endswith(("Open", "Short"))]

    def feed(self, msg: can.Message, now: float) -> bool:
        """Never the backend's: VALVE_Status goes through the shared receive store."""
        return False

    def feedback(self, now: float) -> ValveFeedback:
        """Diff valve states, LH currents [A] and coil faults of the last fresh
        VALVE_Status, its age [s]."""
        st = self.io.rx.store
        age = st.age("ValveSt_DiffPistFb", now)
        if age is None:
            return ValveFeedback()

        def g(n: str) -> float:
            return float(st.get(n, now, math.inf) or 0.0)

        fault = any(g(n) > 0.5 for n in self._coil_faults)
        return ValveFeedback(diff_pist=g("ValveSt_DiffPistFb") > 0.5,
                             diff_rod=g("ValveSt_DiffRodFb") > 0.5,
                             i_lh_pist=g("ValveSt_LhPistCurrent"),
                             i_lh_rod=g("ValveSt_LhRodCurrent"), fault=fault, age=age)

    def send(self, cmd: Command, now: float) -> None:
        """One CTRL_ValveCmd on the machine bus."""
        self.io.tx.send("CTRL_ValveCmd", valve_command_signals(self.io.codec, cmd))
