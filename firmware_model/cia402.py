"""CiA 402 firmware model of the rig's inverter, and the rig's nodes with swapped drives.

:class:`Cia402Drive` is a CANopen slave built on ``canopen.LocalNode`` with the object
dictionary of ``can_db/eds/eha_inverter.eds``: the SDO server (expedited and segmented,
from canopen) answers the master's configuration; NMT (boot-up at power-on; reset
communication -> boot-up ->
PRE-OPERATIONAL, start -> OPERATIONAL, stop, enter pre-operational) and the heartbeat
producer (every ``0x1017`` ms of *simulated* time, i.e. counted in periods, so a lockstep
run stays deterministic) are handled here. The PDOs follow whatever mapping the master
wrote into 0x1400/0x1600 and 0x1800-0x1801/0x1A00-0x1A01 (read when the node starts).

On each SYNC the drive takes the RPDO received since the last SYNC (synchronous RPDO),
runs its power state machine on the controlword (CiA 402 Fig. 4, table below), and tells
the plant's inverter what to do: enable only in *Operation enabled*, speed from the
target velocity (CSV: as received; PV: ramped at the profile acceleration), torque limit
from 0x6072. After the plant's period it samples the plant (statusword, velocity actual,
torque actual, error code, DC link voltage and current) into its TPDOs.

Faults: the plant's inverter trip (``M_INV_STATE == 3``, e.g. an injected device fault)
-> *Fault* with error code 0x2310 (continuous over-current); a command timeout stop of the
plant's inverter while enabled -> *Fault* 0x8250 (RPDO timeout). Entering *Fault* sends an
EMCY and sets 0x603F and 0x1001. A fault-reset edge (controlword bit 7) leaves *Fault* for
*Switch on disabled* once the cause is gone. ``heartbeat_enabled = False`` silences the
heartbeat producer (the test of the master's heartbeat consumer).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from eha_ctrl.drives.cia402_config import COB_ID_BASE, NMT_COB_ID, default_eds
from eha_ctrl.drives.cia402_power import STATUSWORD_OF, PowerState
from eha_ctrl.units import RPM
from firmware_model import slots as L
from firmware_model.nodes import RigNodes

S = PowerState

#: device-side transitions: (from states, controlword mask, value, to) -- first match wins.
#: Fault and fault reset are handled before this table.
TRANSITIONS: tuple[tuple[tuple[PowerState, ...], int, int, PowerState], ...] = (
    ((S.NOT_READY,), 0x0000, 0x0000, S.SWITCH_ON_DISABLED),  # 1: automatic
    ((S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE),
     0x0002, 0x0000, S.SWITCH_ON_DISABLED),  # 7, 9, 10, 12: disable voltage
    ((S.OPERATION_ENABLED,), 0x0006, 0x0002, S.QUICK_STOP_ACTIVE),  # 11: quick stop
    ((S.READY_TO_SWITCH_ON, S.SWITCHED_ON), 0x0006, 0x0002, S.SWITCH_ON_DISABLED),  # 7, 10
    ((S.QUICK_STOP_ACTIVE,), 0x0000, 0x0000, S.SWITCH_ON_DISABLED),  # 12: motor stopped
    ((S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED), 0x0087, 0x0006,
     S.READY_TO_SWITCH_ON),  # 2, 6, 8: shutdown
    ((S.READY_TO_SWITCH_ON, S.OPERATION_ENABLED), 0x008F, 0x0007, S.SWITCHED_ON),  # 3, 5
    ((S.READY_TO_SWITCH_ON, S.SWITCHED_ON), 0x008F, 0x000F, S.OPERATION_ENABLED),  # (3+)4
)

#: objects whose value is the drive's present state (read callback, not the data store)
LIVE = (0x6041, 0x606C, 0x6077, 0x603F, 0x6079, 0x6061, 0x1001, 0x2010)
ERR_OVERCURRENT = 0x2310
ERR_RPDO_TIMEOUT = 0x8250


def device_transition(state: PowerState, cw: int, last_cw: int, cause_active: bool
                      ) -> PowerState:
    """The drive's next power state for controlword ``cw`` (``last_cw``: the previous one).

    >>> device_transition(S.SWITCH_ON_DISABLED, 0x06, 0, False).name
    'READY_TO_SWITCH_ON'
    >>> [device_transition(S.FAULT, 0x80, last, False).name for last in (0x00, 0x80)]
    ['SWITCH_ON_DISABLED', 'FAULT']
    """
    if state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
        if state == S.FAULT and cw & 0x80 and not last_cw & 0x80 and not cause_active:
            return S.SWITCH_ON_DISABLED  # 15: fault reset
        return S.FAULT if state == S.FAULT_REACTION_ACTIVE else state  # 14: reaction done
    for froms, mask, value, to in TRANSITIONS:
        if state in froms and cw & mask == value:
            return to
    return state


class Cia402Drive:
    """The simulated inverter as a CiA 402 slave (see module doc)."""

    name = "INV"

    def __init__(self, bus: Any, node_id: int = 5, eds: str | Path | None = None, *,
                 period: float = 1e-3, velocity_unit: float = 0.1) -> None:
        self.node_id = node_id
        self.period = period
        self.velocity_unit = velocity_unit  # [rpm] per increment
        self.od = canopen.import_od(str(eds or default_eds()), node_id)
        self.net = canopen.Network(bus)  # fed by on_frame, never connect()ed
        self.node = canopen.LocalNode(node_id, self.od)
        self.net.add_node(self.node)
        self.net.unsubscribe(0, self.node.nmt.on_command)  # NMT handled here
        self.node._write_callbacks.remove(self.node.nmt.on_write)  # heartbeat: simulated time
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.bus = bus
        self.nmt = 127  # PRE-OPERATIONAL after power-on
        self.state = S.SWITCH_ON_DISABLED
        self.controlword = 0
        self.target = 0  # 0x60FF [increments]
        self.max_torque = 0  # 0x6072 [per mille]
        self.mode = 0
        self.error_code = 0
        self.w_profile = 0.0  # PV: ramped speed request [rad/s]
        self._rpdo: bytes | None = None
        self._fresh = False
        self._syncs = 0
        self.periods = 0
        self.heartbeat_enabled = True
        self.tx_on_sync = False  # real time: TPDOs right on SYNC, from the last sample
        self._meas: np.ndarray | None = None
        self._rx_map: list[tuple[int, int, int]] = []
        self._tx_maps: list[tuple[int, int, list[tuple[int, int, int]]]] = []
        self.counts = {"rpdo": 0, "sync": 0, "sdo": 0, "nmt": 0, "emcy": 0}
        if bus is not None:  # power-on: boot-up message, then PRE-OPERATIONAL
            self._send(COB_ID_BASE["heartbeat"] + node_id, b"\x00")

    # ---------------------------------------------------------------- object dictionary
    def _var(self, index: int, sub: int) -> ODVariable:
        obj = self.od[index]
        return obj if isinstance(obj, ODVariable) else obj[sub]

    def _raw(self, index: int, sub: int = 0) -> int:
        """A stored (configuration) value, without the live-value read callback."""
        var = self._var(index, sub)
        data = self.node.data_store.get(index, {}).get(sub)
        if data is not None:
            return int(var.decode_raw(data))
        return int(var.value if var.value is not None else (var.default or 0))

    @property
    def rated_torque(self) -> float:
        """[N*m] from 0x6076 (mN*m)."""
        return self._raw(0x6076) * 1e-3

    def _live(self) -> dict[int, int]:
        m = self._meas
        sw = STATUSWORD_OF[self.state] | 0x0200  # bit 9 remote
        vel = tq = mv = ma10 = 0
        if m is not None:
            vel = round(float(m[L.M_SPEED]) / (self.velocity_unit * RPM))
            tq = round(float(m[L.M_TORQUE]) / self.rated_torque * 1000.0)
            mv = max(0, round(float(m[L.M_U_DC]) * 1000.0))
            ma10 = round(float(m[L.M_I_DC]) * 100.0)
        return {0x6041: sw, 0x606C: vel, 0x6077: max(-32768, min(32767, tq)),
                0x603F: self.error_code, 0x6079: mv, 0x6061: self.mode,
                0x1001: 1 if self.error_code else 0, 0x2010: max(-32768, min(32767, ma10))}

    def _on_read(self, index: int, subindex: int, od: ODVariable) -> int | None:
        if subindex != 0 or index not in LIVE:
            return None
        return self._live()[index]

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        self.counts["sdo"] += 1
        if index == 0x6060:
            v = struct.unpack("<b", data)[0]
            if v not in (3, 9):
                raise SdoAbortedError(0x06090030)  # value range exceeded
            self.mode = v
        elif index == 0x1017:
            pass  # kept in the data store; the producer reads it each period

    def _entries(self, map_index: int) -> list[tuple[int, int, int]]:
        n = self._raw(map_index, 0)
        out = []
        for i in range(1, n + 1):
            v = self._raw(map_index, i)
            out.append((v >> 16, (v >> 8) & 0xFF, v & 0xFF))
        return out

    def _configure_pdos(self) -> None:
        self._rx_map = self._entries(0x1600)
        self._tx_maps = []
        for com, mp in ((0x1800, 0x1A00), (0x1801, 0x1A01)):
            cob = self._raw(com, 1)
            if cob & 0x80000000:
                continue
            self._tx_maps.append((cob & 0x7FF, self._raw(com, 2), self._entries(mp)))
        self._rpdo_cob = self._raw(0x1400, 1) & 0x7FF
        self._rpdo_valid = not self._raw(0x1400, 1) & 0x80000000

    def _pack(self, entries: Sequence[tuple[int, int, int]], values: dict[int, int]) -> bytes:
        out = b""
        for idx, sub, _bits in entries:
            out += self._var(idx, sub).encode_raw(values.get(idx, 0))
        return out

    # ---------------------------------------------------------------- bus
    def _send(self, can_id: int, data: bytes) -> None:
        self.net.send_message(can_id, data)

    def _on_nmt(self, data: bytes) -> None:
        if len(data) != 2 or data[1] not in (0, self.node_id):
            return
        cmd = data[0]
        self.counts["nmt"] += 1
        if cmd in (0x81, 0x82):  # reset node / reset communication
            self.nmt = 0
            self._send(COB_ID_BASE["heartbeat"] + self.node_id, b"\x00")  # boot-up
            self.nmt = 127
            self.periods = 0
        elif cmd == 0x01:
            self._configure_pdos()
            self.nmt = 5
            self._send(COB_ID_BASE["heartbeat"] + self.node_id, bytes([self.nmt]))
        elif cmd == 0x02:
            self.nmt = 4
        elif cmd == 0x80:
            self.nmt = 127

    def on_frame(self, msg: can.Message) -> bool:
        """Take one frame; True if it was the drive's alone (SYNC is shared: False)."""
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return False
        cid = msg.arbitration_id
        data = bytes(msg.data)
        if cid == NMT_COB_ID:
            self._on_nmt(data)
            return True
        if cid == COB_ID_BASE["SDO rx"] + self.node_id:
            if self.nmt in (127, 5):
                self.net.notify(cid, bytearray(data), 0.0)  # canopen's SDO server answers
            return True
        if self.nmt == 5 and self._rpdo_valid and cid == self._rpdo_cob:
            self._rpdo = data
            self.counts["rpdo"] += 1
            return True
        if cid == self._raw(0x1005) & 0x7FF:
            self.on_sync()
            return len(data) == 0  # the host's 4-byte HOST_Sync also steps the rig
        return False

    _rpdo_cob = -1
    _rpdo_valid = False

    def on_sync(self) -> None:
        """SYNC: take the RPDO of the last period, step the power state machine."""
        self.counts["sync"] += 1
        self._syncs += 1
        self._fresh = False
        last = self.controlword
        if self._rpdo is not None and self.nmt == 5:
            off = 0
            for idx, sub, bits in self._rx_map:
                n = bits // 8
                v = int(self._var(idx, sub).decode_raw(self._rpdo[off:off + n]))
                off += n
                if idx == 0x6040:
                    self.controlword = v
                elif idx == 0x60FF:
                    self.target = v
                elif idx == 0x6072:
                    self.max_torque = v
            self._rpdo = None
            self._fresh = True
        cause = self._meas is not None and float(self._meas[L.M_INV_STATE]) == 3.0
        if self.nmt != 5:
            self.controlword = 0
        self.state = device_transition(self.state, self.controlword, last, cause)
        if self.state == S.SWITCH_ON_DISABLED and self.error_code:
            self.error_code = 0
        if self.tx_on_sync and self._meas is not None:
            for f in self._tpdos(real_time=True):
                self.bus.send(f)

    def _fault(self, code: int) -> None:
        if self.state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
            return
        self.state = S.FAULT
        self.error_code = code
        self.counts["emcy"] += 1
        self._send(COB_ID_BASE["EMCY"] + self.node_id, struct.pack("<HB5s", code, 0x01, bytes(5)))

    def apply(self, c: np.ndarray) -> None:
        """Overwrite the plant's inverter command columns for the period that starts."""
        enabled = self.state == S.OPERATION_ENABLED
        w = self.target * self.velocity_unit * RPM
        if self.mode == 3:  # PV: profile ramp at 0x6083 / 0x6084 [increments/s]
            acc = self._raw(0x6083) * self.velocity_unit * RPM
            dw = acc * self.period
            self.w_profile = min(w, self.w_profile + dw) if w > self.w_profile else max(
                w, self.w_profile - dw)
            w = self.w_profile if enabled else 0.0
            if not enabled:
                self.w_profile = 0.0
        c[L.C_SPEED] = w if enabled else 0.0
        c[L.C_ENABLE] = 1.0 if enabled else 0.0
        c[L.C_TORQUE_LIMIT] = self.max_torque * 1e-3 * self.rated_torque
        c[L.C_VALID] = 1.0 if self._fresh else 0.0

    def _tpdos(self, real_time: bool = False) -> list[can.Message]:
        out = []
        values = self._live()
        for cob, ttype, entries in self._tx_maps:
            if 1 <= ttype <= 240 and (self._syncs - 1) % ttype == 0:
                out.append(can.Message(arbitration_id=cob, is_extended_id=False, is_fd=False,
                                       data=self._pack(entries, values)))
        return out

    def frames(self, meas: np.ndarray) -> list[can.Message]:
        """The drive's frames after the plant's period: TPDOs (lockstep), heartbeat."""
        self._meas = meas.copy()
        st = float(meas[L.M_INV_STATE])
        if st == 3.0:
            self._fault(ERR_OVERCURRENT)
        elif st == 2.0 and self.state == S.OPERATION_ENABLED:
            self._fault(ERR_RPDO_TIMEOUT)
        out: list[can.Message] = []
        if self.nmt == 5 and not self.tx_on_sync:
            out += self._tpdos()
        self.periods += 1
        hb_ms = self._raw(0x1017)
        if hb_ms and self.heartbeat_enabled and self.nmt != 0:
            every = max(1, round(hb_ms * 1e-3 / self.period))
            if self.periods % every == 0:
                out.append(can.Message(arbitration_id=COB_ID_BASE["heartbeat"] + self.node_id,
                                       is_extended_id=False, is_fd=False,
                                       data=bytes([self.nmt])))
        return out


class DriveRigNodes(RigNodes):
    """:class:`RigNodes` with the inverter and/or the valve driver replaced by other devices.

    A device has ``name`` ("INV" or "VALVE"), ``on_frame(msg) -> bool`` (True: consumed),
    ``apply(cmd_array)`` (its plant command columns) and ``frames(meas) -> list`` (sent in
    place of the project's INV_Status / VALVE_Status).
    """

    def __init__(self, bus: object, *, inverter: Any = None, valves: Any = None,
                 **kwargs: Any) -> None:
        super().__init__(bus, **kwargs)
        self.devices = [d for d in (inverter, valves) if d is not None]
        self._replaced = {self.codec.message(n).frame_id for n, d in
                          (("INV_Status", inverter), ("VALVE_Status", valves)) if d is not None}
        self._own_ids = {(m.frame_id, m.is_extended_frame) for m in self.codec.db.messages}
        self._valve_ids = set() if valves is None else {
            (m.frame_id, m.is_extended) for m in valves.map.messages.values()}

    def device_of(self, msg: can.Message) -> str | None:
        """"VALVE" for the valve driver's frames, "INV" for any other frame not of the
        project DBC, None for the project's."""
        key = (msg.arbitration_id, msg.is_extended_id)
        if key in self._own_ids:
            return None
        return "VALVE" if key in self._valve_ids else "INV"

    def on_frame(self, msg: can.Message) -> str | None:
        for d in self.devices:
            if d.on_frame(msg):
                return str(d.name)
        return super().on_frame(msg)

    def command(self) -> np.ndarray:
        c = super().command()
        for d in self.devices:
            d.apply(c)
        return c

    def frames(self, meas: np.ndarray, sim_time: float) -> list[can.Message]:
        own = super().frames(meas, sim_time)
        out: list[can.Message] = []
        for f in own:
            if f.arbitration_id in self._replaced:
                name = "INV" if f.arbitration_id == self.codec.message("INV_Status").frame_id \
                    else "VALVE"
                for d in self.devices:
                    if d.name == name:
                        out += d.frames(meas)
            else:
                out.append(f)
        return out
