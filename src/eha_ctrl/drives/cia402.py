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
the SYNC itself (``sync_producer``), right after the RPDO of each period (DLC 0), or,
with the loop as the period's clock (:mod:`eha_ctrl.period_sync`), at the period's start
(:meth:`Cia402Inverter.period_start`).

SDO transfers are expedited only (all configured objects are <= 4 bytes). canopen's
``SdoClient`` waits for the response in the calling thread; the control loop reads the
bus in that thread, so the transfer is run here as a non-blocking chain fed by
:meth:`feed`. The object dictionary (data types, defaults, identity) comes from the EDS
through ``canopen.import_od``.

The settings, COB-IDs and PDO layout are in :mod:`.cia402_config`, the power state
machine in :mod:`.cia402_power`, the start-up chain and the EDS check in
:mod:`.cia402_sdo`; their names are importable from here as well. This module (and
:mod:`.cia402_sdo`) needs the optional package ``canopen`` (``pip install
'eha-ctrl[canopen]'``); the daemon imports it only when ``inverter = "cia402"``.
"""


from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

import can
from canopen.objectdictionary import ObjectDictionary

from eha_ctrl.drives.base import DriveBackend, DriveFeedback, DriveIO, DriveSettings
from eha_ctrl.drives.cia402_config import (
    COB_ID_BASE,
    MODES,
    NMT_COB_ID,
    REQUIRED_OBJECTS,
    SYNC_COB_ID,
    Cia402Config,
    cob_ids,
    default_eds,
    pdo_layout,
    project_ids,
)
from eha_ctrl.drives.cia402_power import (
    CONTROLWORD_TABLE,
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    STATUSWORD_OF,
    STATUSWORD_TABLE,
    PowerState,
    controlword,
    feedback_state,
    power_state,
)
from eha_ctrl.drives.cia402_sdo import (
    StartUp,
    Step,
    check_eds,
    od_variable,
    sdo_download,
    sdo_upload,
    startup_chain,
)
from eha_ctrl.errors import DriveError
from eha_ctrl.types import Command
from eha_ctrl.units import RPM

__all__ = [
    "COB_ID_BASE", "CONTROLWORD_TABLE", "CW_DISABLE_VOLTAGE", "CW_ENABLE_OPERATION",
    "CW_FAULT_RESET", "CW_SHUTDOWN", "CW_SWITCH_ON", "MODES", "NMT_COB_ID", "REQUIRED_OBJECTS",
    "RPM", "STATUSWORD_OF", "STATUSWORD_TABLE", "SYNC_COB_ID", "Cia402Config", "Cia402Inverter",
    "DriveError", "PowerState", "StartUp", "Step", "check_eds", "cia402_factory", "cob_ids",
    "controlword", "default_eds", "feedback_state", "pdo_layout", "power_state", "project_ids",
]


class Cia402Inverter(DriveBackend[DriveFeedback]):
    """The inverter backend (see module doc); construct with :func:`cia402_factory`."""

    def __init__(self, io: DriveIO, config: Cia402Config | None = None) -> None:
        self.io = io
        self.cfg = config if config is not None else Cia402Config()
        taken = {m.frame_id: m.name for m in io.codec.db.messages}
        taken.pop(self.cfg.sync_cob_id, None)  # HOST_Sync doubles as the CANopen SYNC
        self.od: ObjectDictionary = check_eds(self.cfg, taken)
        self.ids = cob_ids(self.cfg.node_id, self.cfg.sync_cob_id)
        self._mine = {self.ids[k] for k in ("EMCY", "TPDO1", "TPDO2", "SDO tx", "heartbeat")}
        self.mode_value, self.mode_bit = MODES[self.cfg.mode]
        self.su = StartUp(steps=startup_chain(self.cfg, self.od))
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
    @property
    def ready(self) -> bool:
        """Start-up done: configured, checked and OPERATIONAL (the drive may be enabled)."""
        return self.su.done and not self.su.error

    @property
    def error(self) -> str:
        """Why the start-up failed ('' while it runs or when it succeeded)."""
        return self.su.error

    def startup_step(self) -> str:
        """The start-up step in flight ('-' once the chain has run)."""
        su = self.su
        if su.pos >= len(su.steps):
            return "-"
        return str(su.steps[su.pos].what)

    @classmethod
    def from_settings(cls, settings: DriveSettings) -> Callable[[DriveIO], Cia402Inverter]:
        """The factory for ``settings.cia402`` (the EDS is checked when it is built)."""
        return cia402_factory(settings.cia402)

    @classmethod
    def check_settings(cls, settings: DriveSettings) -> None:
        """Validate ``settings.cia402`` against the project DBC and check the drive's EDS."""
        check_eds(settings.cia402)

    def _fail(self, msg: str) -> None:
        self.su.error = f"cia402 node {self.cfg.node_id}: {msg}"

    def _send_current(self, now: float) -> None:
        su = self.su
        while su.pos < len(su.steps) and not su.error:
            st = su.steps[su.pos]
            su.sent_at = now
            if st.kind == "nmt":
                self._send(NMT_COB_ID, bytes([st.value, self.cfg.node_id]))
                su.pos += 1
                continue
            if st.kind == "write":
                size = max(1, len(od_variable(self.od, st.index, st.sub)) // 8)
                data = st.value.to_bytes(size, "little", signed=False)
                self._send(self.ids["SDO rx"], sdo_download(st.index, st.sub, data))
            elif st.kind == "read":
                self._send(self.ids["SDO rx"], sdo_upload(st.index, st.sub))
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
        self.su = StartUp(steps=startup_chain(self.cfg, self.od))
        self._send_current(now)

    def poll(self, now: float) -> None:
        """Check the start-up step in flight for its timeout (called from feed/send)."""
        su = self.su
        if su.done or su.error or su.pos >= len(su.steps):
            return
        if now - su.sent_at > self.cfg.sdo_timeout:
            self._fail(f"{su.steps[su.pos].what}: expected an answer within "
                       f"{self.cfg.sdo_timeout} s, but got none")

    def answers_sync(self, msg: can.Message) -> bool:
        """TPDO1 and TPDO2 (synchronous)."""
        return not (msg.is_extended_id or msg.is_error_frame) and \
            msg.arbitration_id in (self.ids["TPDO1"], self.ids["TPDO2"])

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

    def feedback(self, now: float) -> DriveFeedback:
        """Speed [rad/s] and torque [N*m] of the last TPDO1, the controller's inverter state
        (see module doc) and the TPDO1's age [s]."""
        self._now = now
        self.poll(now)
        if self.heartbeat_lost(now):
            self._latched = True
        if self._t_tpdo is None:
            return DriveFeedback(state=3 if (self.su.error or self._latched) else 0)
        state = 3 if (self._latched or self.su.error) else feedback_state(self.power_state)
        return DriveFeedback(speed=self._speed, torque=self._torque, state=state,
                             age=now - self._t_tpdo)

    def period_start(self, now: float) -> None:
        """The loop's SYNC went out: from now on the SYNC is produced at the start of the
        period (DLC 0, on a drive bus of its own; on the machine bus ``HOST_Sync`` is it),
        no longer after the RPDO."""
        self._sync_at_start = True
        if self.cfg.sync_producer and self.io.drive_bus is not getattr(self.io, "bus", None):
            self._send(self.cfg.sync_cob_id, b"")

    _sync_at_start = False

    def send(self, cmd: Command, now: float) -> None:
        """The period's RPDO (controlword, target velocity, max torque), then SYNC if producing
        (and the loop does not produce it at the period's start)."""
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
        if c.sync_producer and not self._sync_at_start:
            self._send(c.sync_cob_id, b"")

    def stop(self) -> None:
        """Disable the drive (controlword Disable voltage) and stop the node (NMT stop)."""
        if self.ready:
            self._send(self.ids["RPDO1"], struct.pack("<HiH", CW_DISABLE_VOLTAGE, 0, 0))
            if self.cfg.sync_producer:
                self._send(self.cfg.sync_cob_id, b"")
            self._send(NMT_COB_ID, bytes([0x80, self.cfg.node_id]))  # to PRE-OPERATIONAL


def cia402_factory(config: Cia402Config | None = None,
                   **kwargs: Any) -> Callable[[DriveIO], Cia402Inverter]:
    """A ``BusIO`` backend factory: ``BusIO(bus, inverter=cia402_factory(node_id=5))``."""
    cfg = config if config is not None else Cia402Config(**kwargs)
    if config is not None and kwargs:
        raise DriveError(f"cia402_factory: expected config or keywords, but got both "
                         f"({sorted(kwargs)})")

    def make(io: DriveIO) -> Cia402Inverter:
        return Cia402Inverter(io, cfg)

    return make
