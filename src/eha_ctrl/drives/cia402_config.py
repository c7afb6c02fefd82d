"""CiA 402 backend settings and the drive's bus layout: COB-IDs, PDOs, required objects.

Everything here is plain data and checks, without the ``canopen`` package (the firmware
models and the recording decoder use it as well):

- :class:`Cia402Config`: the backend's settings and their validation (COB-IDs free on
  the bus);
- :data:`COB_ID_BASE`: the CANopen predefined connection set (COB-ID = base + node ID),
  :func:`cob_ids`;
- :func:`pdo_layout`: the PDOs the backend configures; :data:`REQUIRED_OBJECTS`: the
  objects it reads, writes or maps; :data:`MODES`: the supported modes of operation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import can_db
from eha_ctrl.errors import DriveError

#: COB-ID of the NMT master's commands
NMT_COB_ID = 0x000
#: default COB-ID of the CANopen SYNC (the project's ``HOST_Sync`` doubles as it)
SYNC_COB_ID = 0x080
#: the predefined connection set (CiA 301): function -> COB-ID base; a node's COB-ID is
#: base + node ID
COB_ID_BASE: dict[str, int] = {
    "EMCY": 0x080, "TPDO1": 0x180, "RPDO1": 0x200, "TPDO2": 0x280,
    "SDO tx": 0x580, "SDO rx": 0x600, "heartbeat": 0x700,
}

#: bit of 0x6502 (supported drive modes) and value of 0x6060 per mode
MODES = {"pv": (3, 1 << 2), "csv": (9, 1 << 8)}


def default_eds() -> Path:
    """The EDS of the project's simulated inverter (``can_db/eds/eha_inverter.eds``)."""
    return Path(can_db.__file__).resolve().parent / "eds" / "eha_inverter.eds"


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
    sync_cob_id: int = SYNC_COB_ID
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


def cob_ids(node_id: int, sync: int = SYNC_COB_ID) -> dict[str, int]:
    """The COB-IDs the drive at ``node_id`` uses (predefined connection set).

    >>> {k: hex(v) for k, v in cob_ids(5).items()}["RPDO1"]
    '0x205'
    """
    return {name: base + node_id for name, base in COB_ID_BASE.items()}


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


def project_ids(sync_cob_id: int = SYNC_COB_ID) -> dict[int, str]:
    """Frame IDs of the project DBC other than HOST_Sync (which doubles as the SYNC)."""
    ids = {m.frame_id: m.name for m in can_db.load_database().messages}
    ids.pop(sync_cob_id, None)
    return ids
