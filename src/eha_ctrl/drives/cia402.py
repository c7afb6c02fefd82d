"""CiA 402 inverter backend: NMT start-up, SDO configuration, power state machine, PDOs.

The backend speaks CANopen (CiA 301 + CiA 402) to a drive at ``node_id``:

- **start-up** (a chain of steps, one request in flight at a time, never blocking the loop):
  NMT reset communication -> boot-up -> checks (device type 402, identity, supported drive
  mode) -> PDO configuration written by SDO (RPDO1 controlword + target velocity + max
  torque, synchronous; TPDO1 statusword + velocity actual + torque actual on every SYNC;
  TPDO2 error code + DC link voltage every 10th SYNC) -> producer heartbeat time -> mode of
  operation written and read back -> motor rated torque read (torque scaling) -> NMT start ->
  heartbeat with state OPERATIONAL. A failed check or an unanswered request stops the chain
  and names the object (:attr:`Cia402Inverter.error`); the drive is never enabled then.
- **power state machine** (CiA 402 Fig. 4): every period the controlword that takes the
  drive one transition towards *Operation enabled* (Shutdown -> Switch on -> Enable
  operation); a drive in *Fault* gets a fault-reset edge only on the host's reset request
  (``MotReq_ResetHold``), the same request that leaves HOLD.
- **feedback**: state 1 only in *Operation enabled*; *Fault*, *Fault reaction active*, a
  heartbeat older than ``heartbeat_timeout`` or an NMT state other than OPERATIONAL give
  state 3 (latched until the reset request with the cause gone); *Quick stop active* 2; any
  other state 0. Age is the age of the last TPDO1.

SYNC: the drive's synchronous RPDO acts and its TPDOs are sampled on the CANopen SYNC at
``sync_cob_id`` (default 0x080). In lockstep the host's ``HOST_Sync`` (ID 0x080) *is* that
SYNC, so drive, sensors and plant share one trigger; in real time the backend produces
the SYNC itself (``sync_producer``), right after the RPDO of each period (DLC 0).

SDO transfers are expedited only (all configured objects are <= 4 bytes). canopen's
``SdoClient`` waits for the response in the calling thread; the control loop reads the
bus in that thread, so the transfer is run here as a non-blocking chain fed by
:meth:`feed`. The object dictionary (data types, defaults, identity) comes from the EDS
through ``canopen.import_od``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import Any

import can
import canopen
from canopen.objectdictionary import ObjectDictionary, ODVariable

from eha_ctrl.errors import ProtocolError
from eha_ctrl.types import Command

RPM = 2.0 * math.pi / 60.0  # [rad/s] per rpm


class DriveError(ProtocolError):
    """A drive failed its start-up checks or its configuration (the object is named)."""


def default_eds() -> Path:
    """The EDS of the project's simulated inverter (``can_db/eds/eha_inverter.eds``)."""
    import can_db

    return Path(can_db.__file__).resolve().parent / "eds" / "eha_inverter.eds"


# ---------------------------------------------------------------- CiA 402 state machine
class PowerState(IntEnum):
    """CiA 402 power drive system states (from the statusword)."""

    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


#: statusword (mask, value) -> state, first match wins (CiA 402-2, Table 30)
STATUSWORD_TABLE: tuple[tuple[int, int, PowerState], ...] = (
    (0x4F, 0x00, PowerState.NOT_READY),
    (0x4F, 0x40, PowerState.SWITCH_ON_DISABLED),
    (0x6F, 0x21, PowerState.READY_TO_SWITCH_ON),
    (0x6F, 0x23, PowerState.SWITCHED_ON),
    (0x6F, 0x27, PowerState.OPERATION_ENABLED),
    (0x6F, 0x07, PowerState.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, PowerState.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, PowerState.FAULT),
)

#: the statusword a drive reports in each state (bits 0..6; bit 4 voltage enabled, bit 5
#: quick stop inactive where the state allows)
STATUSWORD_OF: dict[PowerState, int] = {
    PowerState.NOT_READY: 0x00,
    PowerState.SWITCH_ON_DISABLED: 0x40,
    PowerState.READY_TO_SWITCH_ON: 0x21,
    PowerState.SWITCHED_ON: 0x23,
    PowerState.OPERATION_ENABLED: 0x37,
    PowerState.QUICK_STOP_ACTIVE: 0x17,
    PowerState.FAULT_REACTION_ACTIVE: 0x0F,
    PowerState.FAULT: 0x08,
}

CW_DISABLE_VOLTAGE = 0x0000
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080

#: bit of 0x6502 (supported drive modes) and value of 0x6060 per mode
MODES = {"pv": (3, 1 << 2), "csv": (9, 1 << 8)}


def power_state(statusword: int) -> PowerState:
    """The power state a statusword reports.

    >>> power_state(0x0237).name, power_state(0x0250).name, power_state(0x0218).name
    ('OPERATION_ENABLED', 'SWITCH_ON_DISABLED', 'FAULT')
    """
    for mask, value, state in STATUSWORD_TABLE:
        if statusword & mask == value:
            return state
    return PowerState.NOT_READY  # pragma: no cover - the table covers every pattern


#: (state, enable wanted, reset wanted) guards -> controlword; first match wins.
#: ``None`` matches anything. The fault reset is an edge: see :func:`controlword`.
CONTROLWORD_TABLE: tuple[tuple[PowerState | None, bool | None, bool | None, int], ...] = (
    (PowerState.FAULT, None, True, CW_FAULT_RESET),
    (PowerState.FAULT, None, None, CW_DISABLE_VOLTAGE),
    (PowerState.FAULT_REACTION_ACTIVE, None, None, CW_DISABLE_VOLTAGE),
    (None, False, None, CW_SHUTDOWN),
    (PowerState.NOT_READY, True, None, CW_DISABLE_VOLTAGE),
    (PowerState.SWITCH_ON_DISABLED, True, None, CW_SHUTDOWN),
    (PowerState.READY_TO_SWITCH_ON, True, None, CW_SWITCH_ON),
    (PowerState.SWITCHED_ON, True, None, CW_ENABLE_OPERATION),
    (PowerState.OPERATION_ENABLED, True, None, CW_ENABLE_OPERATION),
    (PowerState.QUICK_STOP_ACTIVE, True, None, CW_SHUTDOWN),
)


def controlword(state: PowerState, enable: bool, reset: bool, last: int) -> int:
    """The controlword of this period: one transition towards the wanted state.

    A fault reset needs a rising edge of bit 7, so after a period with the bit set the
    next one clears it (the drive sees 0 -> 1 -> 0 -> 1 while the reset is wanted).

    >>> hex(controlword(PowerState.SWITCH_ON_DISABLED, True, False, 0))
    '0x6'
    >>> [hex(controlword(PowerState.FAULT, True, True, last)) for last in (0, 0x80)]
    ['0x80', '0x0']
    """
    for st, en, rs, cw in CONTROLWORD_TABLE:
        if (st is None or st == state) and (en is None or en == enable) and (
                rs is None or rs == reset):
            if cw == CW_FAULT_RESET and last & CW_FAULT_RESET:
                return CW_DISABLE_VOLTAGE
            return cw
    return CW_DISABLE_VOLTAGE  # pragma: no cover - the table ends with catch-alls


# ---------------------------------------------------------------- configuration
@dataclass(frozen=True)
class Cia402Config:
    """Settings of the CiA 402 backend (units in brackets)."""

    node_id: int = 5
    eds: str = ""  #: EDS of the drive ('' = the simulated inverter's)
    mode: str = "csv"  #: "csv" (cyclic synchronous velocity) or "pv" (profile velocity)
    velocity_unit: float = 0.1  #: [rpm] per increment of 0x60FF / 0x606C
    heartbeat_period: float = 0.01  #: [s] producer heartbeat time written to 0x1017
    heartbeat_timeout: float = 0.05  #: [s] consumer: older heartbeat -> state 3
    sdo_timeout: float = 0.5  #: [s] per SDO / NMT step of the start-up
    sync_cob_id: int = 0x080
    sync_producer: bool = False  #: send the SYNC after each RPDO (real time)
    profile_acceleration: float = 4e5  #: [rpm/s] PV mode only
    check_identity: bool = True  #: compare 0x1018 vendor ID / product code with the EDS
    tpdo2_every: int = 10  #: TPDO2 (error code, DC voltage) every n-th SYNC
    #: manufacturer object of the DC link current [10 mA, INTEGER16] mapped into TPDO2
    #: (0: none; the simulated inverter has it at 0x2010)
    dc_current_object: int = 0

    def validate(self, taken_ids: dict[int, str] | None = None) -> None:
        """Range checks; ``taken_ids`` (frame ID -> name) are IDs other nodes use."""
        def bad(key: str, exp: str, got: object) -> DriveError:
            return DriveError(f"cia402 key {key!r}: expected {exp}, but got {got!r}")

        if not 1 <= self.node_id <= 127:
            raise bad("node_id", "1 <= node_id <= 127", self.node_id)
        if self.mode not in MODES:
            raise bad("mode", f"one of {sorted(MODES)}", self.mode)
        if not 0.0 < self.velocity_unit <= 100.0:
            raise bad("velocity_unit", "0 < velocity_unit <= 100 rpm", self.velocity_unit)
        if not 0.001 <= self.heartbeat_period <= 65.535:
            raise bad("heartbeat_period", "0.001 <= value <= 65.535 s", self.heartbeat_period)
        if not self.heartbeat_timeout > 1.5 * self.heartbeat_period:
            raise bad("heartbeat_timeout", f"> 1.5 * heartbeat_period = "
                      f"{1.5 * self.heartbeat_period:g} s", self.heartbeat_timeout)
        if not 1 <= self.tpdo2_every <= 240:
            raise bad("tpdo2_every", "1 <= value <= 240", self.tpdo2_every)
        if self.dc_current_object and not 0x2000 <= self.dc_current_object <= 0x5FFF:
            raise bad("dc_current_object", "0 or a manufacturer object 0x2000..0x5FFF",
                      self.dc_current_object)
        for name, cob in cob_ids(self.node_id, self.sync_cob_id).items():
            if taken_ids and cob in taken_ids:
                raise DriveError(
                    f"cia402 node_id {self.node_id}: expected COB-IDs free on the bus, but got "
                    f"{name} 0x{cob:03X} = {taken_ids[cob]} (choose another node_id)")


def cob_ids(node_id: int, sync: int = 0x080) -> dict[str, int]:
    """The COB-IDs the drive at ``node_id`` uses (predefined connection set).

    >>> {k: hex(v) for k, v in cob_ids(5).items()}["RPDO1"]
    '0x205'
    """
    return {"EMCY": 0x080 + node_id, "TPDO1": 0x180 + node_id, "RPDO1": 0x200 + node_id,
            "TPDO2": 0x280 + node_id, "SDO tx": 0x580 + node_id, "SDO rx": 0x600 + node_id,
            "heartbeat": 0x700 + node_id}


#: objects the backend reads, writes or maps (index, sub-index, what for)
REQUIRED_OBJECTS: tuple[tuple[int, int, str], ...] = (
    (0x1000, 0, "device type"), (0x1005, 0, "COB-ID SYNC"),
    (0x1017, 0, "producer heartbeat time"), (0x1018, 2, "identity"),
    (0x1400, 2, "RPDO1 communication"), (0x1600, 3, "RPDO1 mapping"),
    (0x1800, 2, "TPDO1 communication"), (0x1A00, 3, "TPDO1 mapping"),
    (0x1801, 2, "TPDO2 communication"), (0x1A01, 2, "TPDO2 mapping"),
    (0x603F, 0, "error code"), (0x6040, 0, "controlword"), (0x6041, 0, "statusword"),
    (0x6060, 0, "modes of operation"), (0x6061, 0, "modes of operation display"),
    (0x606C, 0, "velocity actual value"), (0x6072, 0, "max torque"),
    (0x6076, 0, "motor rated torque"), (0x6077, 0, "torque actual value"),
    (0x6079, 0, "DC link circuit voltage"), (0x60FF, 0, "target velocity"),
    (0x6502, 0, "supported drive modes"),
)


def pdo_layout(cfg: Cia402Config) -> dict[str, tuple[int, int, int, int, tuple[int, ...]]]:
    """The PDOs the backend configures: name -> (COB-ID, communication index, mapping
    index, transmission type, mapping entries ``index << 16 | sub << 8 | bits``).

    >>> [hex(e) for e in pdo_layout(Cia402Config())["TPDO1"][4]]
    ['0x60410010', '0x606c0020', '0x60770010']
    """
    ids = cob_ids(cfg.node_id, cfg.sync_cob_id)
    tpdo2 = (0x603F0010, 0x60790020) + (
        (cfg.dc_current_object << 16 | 0x10,) if cfg.dc_current_object else ())
    return {
        "RPDO1": (ids["RPDO1"], 0x1400, 0x1600, 1, (0x60400010, 0x60FF0020, 0x60720010)),
        "TPDO1": (ids["TPDO1"], 0x1800, 0x1A00, 1, (0x60410010, 0x606C0020, 0x60770010)),
        "TPDO2": (ids["TPDO2"], 0x1801, 0x1A01, cfg.tpdo2_every, tpdo2),
    }


def feedback_state(ps: PowerState) -> int:
    """The controller's inverter state for a power state: 1 enabled, 2 quick stop, 3 fault,
    0 otherwise (a heartbeat loss is 3 as well, see :meth:`Cia402Inverter.feedback`)."""
    if ps in (PowerState.FAULT, PowerState.FAULT_REACTION_ACTIVE):
        return 3
    return {PowerState.OPERATION_ENABLED: 1, PowerState.QUICK_STOP_ACTIVE: 2}.get(ps, 0)


def project_ids(sync_cob_id: int = 0x080) -> dict[int, str]:
    """Frame IDs of the project DBC other than HOST_Sync (which doubles as the SYNC)."""
    import can_db

    ids = {m.frame_id: m.name for m in can_db.load_database().messages}
    ids.pop(sync_cob_id, None)
    return ids


def check_eds(cfg: Cia402Config, taken_ids: dict[int, str] | None = None) -> ObjectDictionary:
    """Check the settings (COB-IDs against ``taken_ids``, default: the project DBC), load
    the drive's EDS and check it has every object the backend uses."""
    cfg.validate(project_ids(cfg.sync_cob_id) if taken_ids is None else taken_ids)
    eds = cfg.eds or str(default_eds())
    try:
        od = canopen.import_od(eds, cfg.node_id)
    except (OSError, ValueError, KeyError) as exc:
        raise DriveError(f"cia402 eds: expected a readable EDS file, but got {eds!r}: "
                         f"{exc}") from None
    extra = ((cfg.dc_current_object, 0, "DC link current"),) if cfg.dc_current_object else ()
    for index, sub, what in REQUIRED_OBJECTS + extra:
        obj = od.get(index)
        ok = obj is not None and (isinstance(obj, ODVariable) or sub in obj)
        if not ok:
            raise DriveError(f"cia402 eds {eds}: expected object 0x{index:04X}:{sub} ({what}), "
                             f"but got none")
    return od


# ---------------------------------------------------------------- start-up chain
@dataclass
class Step:
    """One start-up step: an NMT command, an SDO read or write, or a wait."""

    kind: str  #: "nmt", "read", "write", "bootup", "operational"
    what: str
    index: int = 0
    sub: int = 0
    value: int = 0
    check: Callable[[int], str | None] | None = None  #: read: None = ok, else the problem
    store: str = ""  #: read: keep the value under this name


@dataclass
class StartUp:
    """Progress of the start-up chain."""

    steps: list[Step] = field(default_factory=list)
    pos: int = 0
    sent_at: float = 0.0
    done: bool = False
    error: str = ""
    values: dict[str, int] = field(default_factory=dict)


def _sdo_download(index: int, sub: int, data: bytes) -> bytes:
    n = len(data)
    cmd = 0x23 | ((4 - n) << 2)
    return struct.pack("<BHB", cmd, index, sub) + data + bytes(4 - n)


def _sdo_upload(index: int, sub: int) -> bytes:
    return struct.pack("<BHB", 0x40, index, sub) + bytes(4)


class Cia402Inverter:
    """The inverter backend (see module doc); construct with :func:`cia402_factory`."""

    def __init__(self, io: Any, config: Cia402Config | None = None) -> None:
        self.io = io
        self.cfg = config if config is not None else Cia402Config()
        taken = {m.frame_id: m.name for m in io.codec.db.messages}
        taken.pop(self.cfg.sync_cob_id, None)  # HOST_Sync doubles as the CANopen SYNC
        self.od: ObjectDictionary = check_eds(self.cfg, taken)
        self.ids = cob_ids(self.cfg.node_id, self.cfg.sync_cob_id)
        self._mine = {self.ids[k] for k in ("EMCY", "TPDO1", "TPDO2", "SDO tx", "heartbeat")}
        self.mode_value, self.mode_bit = MODES[self.cfg.mode]
        self.su = StartUp(steps=self._chain())
        self.started = False
        self.statusword = 0
        self.error_code = 0
        self.emcy: list[tuple[int, int]] = []  #: (error code, error register) received
        self.dc_voltage = math.nan  #: [V]
        self.dc_current = math.nan  #: [A] (with ``dc_current_object``)
        self.rated_torque = math.nan  #: [N*m], read from 0x6076 at start-up
        self._speed = math.nan
        self._torque = math.nan
        self._t_tpdo: float | None = None
        self._t_hb: float | None = None
        self.nmt_state: int | None = None
        self._latched = False  #: heartbeat / NMT loss seen, until the reset request
        self._cw = 0
        self._now = 0.0
        self.counts = {"rpdo": 0, "tpdo1": 0, "tpdo2": 0, "heartbeat": 0, "emcy": 0,
                       "bad_length": 0}

    # ---------------------------------------------------------------- the chain
    def _var(self, index: int, sub: int = 0) -> ODVariable:
        obj = self.od[index]
        return obj if isinstance(obj, ODVariable) else obj[sub]

    def _w(self, what: str, index: int, sub: int, value: int) -> Step:
        return Step("write", what, index, sub, int(value))

    def _chain(self) -> list[Step]:
        c = self.cfg
        vendor = int(self._var(0x1018, 1).default or 0)
        product = int(self._var(0x1018, 2).default or 0)

        def device_type(v: int) -> str | None:
            if v & 0xFFFF == 402:
                return None
            return f"device profile 402 (0x1000 low word 0x0192), but got 0x{v:08X}"

        def ident(exp: int, what: str) -> Callable[[int], str | None]:
            def chk(v: int) -> str | None:
                if not c.check_identity or v == exp:
                    return None
                return f"{what} 0x{exp:08X} (EDS), but got 0x{v:08X}"
            return chk

        def modes(v: int) -> str | None:
            return None if v & self.mode_bit else (
                f"drive mode {c.mode} supported (0x6502 bit {self.mode_bit.bit_length() - 1}), "
                f"but got 0x{v:08X}")

        def mode_shown(v: int) -> str | None:
            v = v - 256 if v > 127 else v
            return None if v == self.mode_value else f"mode {self.mode_value}, but got {v}"

        def torque(v: int) -> str | None:
            return None if v > 0 else f"a motor rated torque > 0 mN*m, but got {v}"

        steps = [
            Step("nmt", "NMT reset communication", value=0x82),
            Step("bootup", "boot-up message"),
            Step("read", "0x1000 device type", 0x1000, 0, check=device_type),
            Step("read", "0x1018:1 vendor ID", 0x1018, 1, check=ident(vendor, "vendor ID")),
            Step("read", "0x1018:2 product code", 0x1018, 2, check=ident(product, "product code")),
            Step("read", "0x6502 supported drive modes", 0x6502, 0, check=modes),
        ]
        for name, (cob, com, mp, ttype, entries) in pdo_layout(c).items():
            steps.append(self._w(f"{name} disable", com, 1, cob | 0x80000000))
            steps.append(self._w(f"{name} transmission type", com, 2, ttype))
            steps.append(self._w(f"{name} mapping count 0", mp, 0, 0))
            for i, e in enumerate(entries):
                steps.append(self._w(f"{name} mapping {i + 1}", mp, i + 1, e))
            steps.append(self._w(f"{name} mapping count", mp, 0, len(entries)))
            steps.append(self._w(f"{name} enable", com, 1, cob))
        steps.append(self._w("0x1005 COB-ID SYNC", 0x1005, 0, c.sync_cob_id))
        steps.append(self._w("0x1017 producer heartbeat time", 0x1017, 0,
                             round(c.heartbeat_period * 1000)))
        steps.append(self._w("0x6060 modes of operation", 0x6060, 0, self.mode_value & 0xFF))
        if c.mode == "pv":
            acc = round(c.profile_acceleration / c.velocity_unit)
            steps.append(self._w("0x6083 profile acceleration", 0x6083, 0, acc))
            steps.append(self._w("0x6084 profile deceleration", 0x6084, 0, acc))
        steps += [
            Step("read", "0x6061 modes of operation display", 0x6061, 0, check=mode_shown),
            Step("read", "0x6076 motor rated torque", 0x6076, 0, check=torque,
                 store="rated_torque"),
            Step("read", "0x6041 statusword", 0x6041, 0, store="statusword"),
            Step("nmt", "NMT start remote node", value=0x01),
            Step("operational", "heartbeat in state OPERATIONAL"),
        ]
        return steps

    @property
    def ready(self) -> bool:
        """Start-up done: configured, checked and OPERATIONAL (the drive may be enabled)."""
        return self.su.done and not self.su.error

    @property
    def error(self) -> str:
        """Why the start-up failed ('' while it runs or when it succeeded)."""
        return self.su.error

    def _fail(self, msg: str) -> None:
        self.su.error = f"cia402 node {self.cfg.node_id}: {msg}"

    def _send_current(self, now: float) -> None:
        su = self.su
        while su.pos < len(su.steps) and not su.error:
            st = su.steps[su.pos]
            su.sent_at = now
            if st.kind == "nmt":
                self._send(0x000, bytes([st.value, self.cfg.node_id]))
                su.pos += 1
                continue
            if st.kind == "write":
                size = max(1, len(self._var(st.index, st.sub)) // 8)
                data = st.value.to_bytes(size, "little", signed=False)
                self._send(self.ids["SDO rx"], _sdo_download(st.index, st.sub, data))
            elif st.kind == "read":
                self._send(self.ids["SDO rx"], _sdo_upload(st.index, st.sub))
            return  # wait for the answer (or the boot-up / heartbeat)
        if su.pos >= len(su.steps) and not su.error:
            su.done = True
            self.rated_torque = su.values["rated_torque"] * 1e-3
            self.statusword = su.values.get("statusword", 0)
            self.started = True

    def _step_done(self, now: float) -> None:
        self.su.pos += 1
        self._send_current(now)

    def _on_sdo(self, data: bytes, now: float) -> None:
        su = self.su
        if su.done or su.error or su.pos >= len(su.steps) or len(data) < 8:
            return
        st = su.steps[su.pos]
        cmd = data[0]
        index, sub = struct.unpack_from("<HB", data, 1)
        if (index, sub) != (st.index, st.sub):
            return  # not the answer to the request in flight
        if cmd == 0x80:
            code = struct.unpack_from("<I", data, 4)[0]
            self._fail(f"{st.what}: expected an SDO answer, but got abort 0x{code:08X}")
            return
        if st.kind == "write":
            if cmd != 0x60:
                self._fail(f"{st.what}: expected SDO download response 0x60, but got 0x{cmd:02X}")
                return
            self._step_done(now)
            return
        if cmd & 0xE3 != 0x43:
            self._fail(f"{st.what}: expected an expedited SDO upload, but got 0x{cmd:02X}")
            return
        n = 4 - ((cmd >> 2) & 3)
        v = int.from_bytes(data[4:4 + n], "little")
        if st.check is not None:
            problem = st.check(v)
            if problem:
                self._fail(f"{st.what}: expected {problem}")
                return
        if st.store:
            su.values[st.store] = v
        self._step_done(now)

    def _on_heartbeat(self, data: bytes, now: float) -> None:
        if not data:
            self.counts["bad_length"] += 1
            return
        state = data[0] & 0x7F
        self.counts["heartbeat"] += 1
        self._t_hb = now
        self.nmt_state = state
        su = self.su
        if not su.done and not su.error and su.pos < len(su.steps):
            st = su.steps[su.pos]
            if (st.kind == "bootup" and state == 0) or (st.kind == "operational" and state == 5):
                self._step_done(now)

    # ---------------------------------------------------------------- backend interface
    def _send(self, can_id: int, data: bytes) -> None:
        self.io.drive_bus.send(can.Message(arbitration_id=can_id, is_extended_id=False,
                                           data=data, is_fd=False))

    def start(self, now: float) -> None:
        """Begin the start-up chain (answers are taken in :meth:`feed`)."""
        self._now = now
        self.su = StartUp(steps=self._chain())
        self._send_current(now)

    def poll(self, now: float) -> None:
        """Check the start-up step in flight for its timeout (called from feed/send)."""
        su = self.su
        if su.done or su.error or su.pos >= len(su.steps):
            return
        if now - su.sent_at > self.cfg.sdo_timeout:
            self._fail(f"{su.steps[su.pos].what}: expected an answer within "
                       f"{self.cfg.sdo_timeout} s, but got none")

    def feed(self, msg: can.Message, now: float) -> bool | str:
        """Consume the drive's frames; returns "INV_Status" for TPDO1 (completes a period)."""
        self._now = now
        cid = msg.arbitration_id
        if msg.is_extended_id or msg.is_error_frame:
            return False
        if cid == self.ids["RPDO1"] or (cid == self.cfg.sync_cob_id and not msg.data):
            # our own frames looped back by some buses (udp_multicast), or another SYNC
            # producer's (DLC 0: never the 4-byte HOST_Sync)
            return True
        if cid not in self._mine:
            return False
        data = bytes(msg.data)
        if cid == self.ids["SDO tx"]:
            self._on_sdo(data, now)
        elif cid == self.ids["heartbeat"]:
            self._on_heartbeat(data, now)
        elif cid == self.ids["TPDO1"]:
            if len(data) != 8:
                self.counts["bad_length"] += 1
                return True
            sw, vel, tq = struct.unpack("<HiH", data)
            tq = tq - 65536 if tq > 32767 else tq
            self.statusword = sw
            self._speed = vel * self.cfg.velocity_unit * RPM
            self._torque = tq * 1e-3 * self.rated_torque
            self._t_tpdo = now
            self.counts["tpdo1"] += 1
            return "INV_Status"
        elif cid == self.ids["TPDO2"]:
            if len(data) == 6 or (len(data) == 8 and self.cfg.dc_current_object):
                self.error_code, mv = struct.unpack_from("<HI", data)
                self.dc_voltage = mv * 1e-3
                if len(data) == 8:
                    self.dc_current = struct.unpack_from("<h", data, 6)[0] * 0.01
                self.counts["tpdo2"] += 1
            else:
                self.counts["bad_length"] += 1
        elif cid == self.ids["EMCY"] and len(data) == 8:
            code, reg = struct.unpack_from("<HB", data)
            self.emcy.append((code, reg))
            self.counts["emcy"] += 1
        self.poll(now)
        return True

    @property
    def power_state(self) -> PowerState:
        return power_state(self.statusword)

    def heartbeat_lost(self, now: float) -> bool:
        """No heartbeat within ``heartbeat_timeout``, or the node left OPERATIONAL."""
        if not self.started:
            return False
        if self._t_hb is None or now - self._t_hb > self.cfg.heartbeat_timeout:
            return True
        return self.nmt_state != 5

    def _reset_requested(self, now: float) -> bool:
        st = self.io.rx.store
        v = st.get("MotReq_ResetHold", now, 0.1)
        return bool(v)

    def feedback(self, now: float) -> Any:
        from eha_ctrl.loop import DriveFeedback

        self._now = now
        self.poll(now)
        if self.heartbeat_lost(now):
            self._latched = True
        if self._t_tpdo is None:
            return DriveFeedback(state=3 if (self.su.error or self._latched) else 0)
        state = 3 if (self._latched or self.su.error) else feedback_state(self.power_state)
        return DriveFeedback(speed=self._speed, torque=self._torque, state=state,
                             age=now - self._t_tpdo)

    def send(self, cmd: Command, now: float) -> None:
        """The period's RPDO (controlword, target velocity, max torque), then SYNC if producing."""
        now = self._now  # the loop passes no time in lockstep; the last receive time is it
        if not self.ready:
            return
        reset = self._reset_requested(now)
        if self._latched and reset and not self.heartbeat_lost(now):
            self._latched = False
        enable = bool(cmd.enable) and not self._latched
        self._cw = controlword(self.power_state, enable, reset, self._cw)
        c = self.cfg
        vel = round(cmd.speed / (c.velocity_unit * RPM))
        vel = max(-2**31, min(2**31 - 1, vel))
        tq = round(max(0.0, cmd.torque_limit) / self.rated_torque * 1000.0)
        tq = max(0, min(65535, tq))
        self._send(self.ids["RPDO1"], struct.pack("<HiH", self._cw, vel, tq))
        self.counts["rpdo"] += 1
        if c.sync_producer:
            self._send(c.sync_cob_id, b"")

    def stop(self) -> None:
        """Disable the drive (controlword Disable voltage) and stop the node (NMT stop)."""
        if self.ready:
            self._send(self.ids["RPDO1"], struct.pack("<HiH", CW_DISABLE_VOLTAGE, 0, 0))
            if self.cfg.sync_producer:
                self._send(self.cfg.sync_cob_id, b"")
            self._send(0x000, bytes([0x80, self.cfg.node_id]))  # to PRE-OPERATIONAL


def cia402_factory(config: Cia402Config | None = None,
                   **kwargs: Any) -> Callable[[Any], Cia402Inverter]:
    """A ``BusIO`` backend factory: ``BusIO(bus, inverter=cia402_factory(node_id=5))``."""
    cfg = config if config is not None else Cia402Config(**kwargs)
    if config is not None and kwargs:
        raise DriveError(f"cia402_factory: expected config or keywords, but got both "
                         f"({sorted(kwargs)})")

    def make(io: Any) -> Cia402Inverter:
        return Cia402Inverter(io, cfg)

    return make
