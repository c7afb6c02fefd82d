"""The simulated rig's devices as bus nodes: inverter, valve driver, sensor nodes, rig node.

:class:`RigNodes` is the message-level firmware around the plant: it accepts the
controller's command frames through the same end-to-end check a real drive
applies (a frame with a bad CRC, a repeated or a jumping counter is dropped and
counted, the drive's fault bit set), tells the plant which drive saw a fresh
command this period (the drives' own command timeouts then act in the plant),
takes the rig force set-point from the test runner, and builds the status and
sensor frames from the plant's measurements. It holds no clock: the caller passes
receive times and decides when a period ends (lockstep SYNC or a real-time tick).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping

import can
import numpy as np

from eha_ctrl.io.codec import Codec, Value
from eha_ctrl.io.e2e import E2E, E2EReceiver, Verdict
from eha_ctrl.io.tx import Transmitter
from firmware_model import slots as L

INVERTER_CMD = "CTRL_InverterCmd"
VALVE_CMD = "CTRL_ValveCmd"
RIG_FORCE = "HOST_RigForceReq"
SYNC = "HOST_Sync"

#: consecutive clean command frames after which a drive clears its E2E fault bit
E2E_CLEAR_AFTER = 100
#: inverter state on the bus: 0 disabled, 1 enabled, 2 timeout stop, 3 fault
_INV_STATE = {0.0: 0, 1.0: 1, 2.0: 2}


class RigNodes:
    """Bus behaviour of the simulated drives, sensors and load rig (see module doc)."""

    def __init__(self, bus: object, *, codec: Codec | None = None, force0: float = 0.0,
                 rig_state_every: int = 10) -> None:
        self.codec = codec if codec is not None else Codec()
        self.e2e = E2E(self.codec)
        self.rx = E2EReceiver(self.e2e)
        self.tx = Transmitter(bus, self.codec, self.e2e)
        self.cmd = np.zeros(L.NC)
        self.force = float(force0)
        self.force_enabled = True
        self.sync = 0
        self.periods = 0
        self.drops: Counter[str] = Counter()
        self.e2e_fault = {INVERTER_CMD: False, VALVE_CMD: False}
        self._clean = {INVERTER_CMD: 0, VALVE_CMD: 0}
        self._ids = {self.codec.message(n).frame_id: n
                     for n in (INVERTER_CMD, VALVE_CMD, RIG_FORCE, SYNC)}
        self._rig_state_every = rig_state_every
        #: device faults to inject into the plant (bits firmware_model.slots.FAULT_*)
        self.device_faults = 0

    # ------------------------------------------------------------------ receive
    def on_frame(self, msg: can.Message) -> str | None:
        """Take one received frame; returns the message name if it was accepted."""
        name = self._ids.get(msg.arbitration_id)
        if name is None or msg.is_error_frame or msg.is_remote_frame:
            return None
        verdict = self.rx.accept(msg.arbitration_id, msg.data)
        if verdict not in (Verdict.OK, Verdict.UNPROTECTED):
            self.drops[f"{name}:{verdict.value}"] += 1
            if name in self.e2e_fault:
                self.e2e_fault[name] = True
                self._clean[name] = 0
            return None
        if name in self._clean:
            # the E2E fault bit clears after a run of clean frames (a restarted sender)
            self._clean[name] += 1
            if self._clean[name] >= E2E_CLEAR_AFTER:
                self.e2e_fault[name] = False
        _, v = self.codec.decode(msg.arbitration_id, msg.data)
        if name == INVERTER_CMD:
            self.cmd[L.C_SPEED] = float(v["InvCmd_SpeedReq"])
            self.cmd[L.C_ENABLE] = float(v["InvCmd_Enable"])
            self.cmd[L.C_TORQUE_LIMIT] = float(v["InvCmd_TorqueLimit"])
            self.cmd[L.C_VALID] = 1.0
        elif name == VALVE_CMD:
            self.cmd[L.C_I_LHP] = float(v["ValveCmd_LhPist"])
            self.cmd[L.C_I_LHR] = float(v["ValveCmd_LhRod"])
            self.cmd[L.C_DIFF_PIST] = float(v["ValveCmd_DiffPist"])
            self.cmd[L.C_DIFF_ROD] = float(v["ValveCmd_DiffRod"])
            self.cmd[L.C_VALID_VALVES] = 1.0
        elif name == RIG_FORCE:
            self.force = float(v["RigForce_Force"])
            self.force_enabled = bool(v["RigForce_Enable"])
        elif name == SYNC:
            self.sync = int(v["Sync_Counter"])
        return name

    def command(self) -> np.ndarray:
        """The plant command of the period that ends now; freshness flags are then cleared."""
        c = self.cmd.copy()
        c[L.C_FORCE] = self.force
        c[L.C_FAULT] = float(self.device_faults)
        self.cmd[L.C_VALID] = 0.0
        self.cmd[L.C_VALID_VALVES] = 0.0
        return c

    def device_of(self, msg: can.Message) -> str | None:
        """The swapped device ("INV", "VALVE") whose frame ``msg`` is, to be sent on that
        device's bus; None: a frame of the project DBC (always, with the own protocol)."""
        return None

    # ------------------------------------------------------------------ transmit
    def frames(self, meas: np.ndarray, sim_time: float) -> list[can.Message]:
        """Status and sensor frames of one period from the plant's measurement array."""
        m = meas
        inv_state = _INV_STATE.get(float(m[L.M_INV_STATE]), 3)
        vf = int(m[L.M_VALVE_FAULT])
        out = [
            self._frame("INV_Status", {
                "InvSt_State": inv_state,
                "InvSt_Speed": float(m[L.M_SPEED]),
                "InvSt_Torque": float(m[L.M_TORQUE]),
                "InvSt_DcVoltage": float(m[L.M_U_DC]),
                "InvSt_DcCurrent": float(m[L.M_I_DC]),
                "InvSt_FltCmdTimeout": int(inv_state == 2),
                "InvSt_FltCmdE2E": int(self.e2e_fault[INVERTER_CMD]),
            }),
            self._frame("VALVE_Status", {
                "ValveSt_DiffPistFb": int(m[L.M_DIFF_PIST] > 0.5),
                "ValveSt_DiffRodFb": int(m[L.M_DIFF_ROD] > 0.5),
                "ValveSt_LhPistCurrent": float(m[L.M_I_LHP]),
                "ValveSt_LhRodCurrent": float(m[L.M_I_LHR]),
                "ValveSt_FltCmdE2E": int(self.e2e_fault[VALVE_CMD]),
                "ValveSt_FltLhPistOpen": int(vf & L.FAULT_LHP_OPEN != 0),
                "ValveSt_FltLhRodOpen": int(vf & L.FAULT_LHR_OPEN != 0),
                "ValveSt_FltDiffPistOpen": int(vf & L.FAULT_DP_OPEN != 0),
                "ValveSt_FltDiffRodOpen": int(vf & L.FAULT_DR_OPEN != 0),
            }),
            self._frame("SENS_Pressures", {
                "Press_Pist": float(m[L.M_P_PIST]),
                "Press_Rod": float(m[L.M_P_ROD]),
                "Press_A": float(m[L.M_P_A]),
                "Press_B": float(m[L.M_P_B]),
                "Press_Acc": float(m[L.M_P_ACC]),
            }),
            self._frame("SENS_Motion", {
                "Motion_RodPosition": float(m[L.M_X]),
                "Motion_Force": float(m[L.M_F_LC]),
            }),
        ]
        self.periods += 1
        if self.periods % self._rig_state_every == 0:
            out.append(self._frame("RIG_State", {
                "RigSt_State": 1,
                "RigSt_ForceCtrlOn": int(self.force_enabled),
                "RigSt_SyncEcho": self.sync % 2**32,
                "RigSt_SimTime": min(sim_time, 429496.0),
            }))
        return out

    def _frame(self, name: str, signals: Mapping[str, Value]) -> can.Message:
        """Encode with every unspecified signal 0; values clamp to the DBC range (a sensor
        saturates at its range, it does not stop transmitting)."""
        msg = self.codec.message(name)
        skip: tuple[str, ...] = ()
        if self.e2e.is_protected(msg.frame_id):
            lay = self.e2e.layout(name)
            skip = (lay.crc_signal, lay.counter_signal)
        full: dict[str, Value] = {s.name: 0 for s in msg.signals if s.name not in skip}
        for k, v in signals.items():
            full[k] = self.codec.clip(k, v) if isinstance(v, float) else v
        return self.tx.frame(name, full)
