"""CiA 402 start-up over SDO: the EDS check and the chain of NMT / SDO steps.

- :func:`check_eds`: validate the settings, load the drive's EDS (``canopen.import_od``)
  and check it has every object the backend uses;
- :func:`startup_chain`: the steps of the start-up, in order (NMT reset communication ->
  boot-up -> checks of device type, identity and drive mode -> PDO configuration ->
  SYNC COB-ID, heartbeat, mode of operation -> read-backs -> NMT start -> OPERATIONAL);
- :class:`Step`, :class:`StartUp`: one step and the chain's progress;
- :func:`sdo_download`, :func:`sdo_upload`: the expedited SDO requests (all configured
  objects are <= 4 bytes).

The backend (:class:`eha_ctrl.drives.cia402.Cia402Inverter`) runs the chain without
blocking the loop, one request in flight at a time.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import canopen
from canopen.objectdictionary import ObjectDictionary, ODVariable

from eha_ctrl.drives.cia402_config import (
    MODES,
    REQUIRED_OBJECTS,
    Cia402Config,
    default_eds,
    pdo_layout,
    project_ids,
)
from eha_ctrl.errors import DriveError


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


def od_variable(od: ObjectDictionary, index: int, sub: int = 0) -> ODVariable:
    """The object ``index:sub`` of an object dictionary (a variable, or a record's entry)."""
    obj = od[index]
    return obj if isinstance(obj, ODVariable) else obj[sub]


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


def sdo_download(index: int, sub: int, data: bytes) -> bytes:
    """The expedited SDO download request (write) of ``data`` (1..4 bytes) to ``index:sub``."""
    n = len(data)
    cmd = 0x23 | ((4 - n) << 2)
    return struct.pack("<BHB", cmd, index, sub) + data + bytes(4 - n)


def sdo_upload(index: int, sub: int) -> bytes:
    """The SDO upload request (read) of ``index:sub``."""
    return struct.pack("<BHB", 0x40, index, sub) + bytes(4)


def _write(what: str, index: int, sub: int, value: int) -> Step:
    return Step("write", what, index, sub, int(value))


def _pdo_steps(cfg: Cia402Config) -> list[Step]:
    """Disable, map and enable each PDO of :func:`pdo_layout`."""
    steps = []
    for name, (cob, com, mp, ttype, entries) in pdo_layout(cfg).items():
        steps.append(_write(f"{name} disable", com, 1, cob | 0x80000000))
        steps.append(_write(f"{name} transmission type", com, 2, ttype))
        steps.append(_write(f"{name} mapping count 0", mp, 0, 0))
        for i, e in enumerate(entries):
            steps.append(_write(f"{name} mapping {i + 1}", mp, i + 1, e))
        steps.append(_write(f"{name} mapping count", mp, 0, len(entries)))
        steps.append(_write(f"{name} enable", com, 1, cob))
    return steps


def startup_chain(cfg: Cia402Config, od: ObjectDictionary) -> list[Step]:
    """The start-up steps for the drive ``cfg`` describes (identity expected from ``od``)."""
    c = cfg
    mode_value, mode_bit = MODES[c.mode]
    vendor = int(od_variable(od, 0x1018, 1).default or 0)
    product = int(od_variable(od, 0x1018, 2).default or 0)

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
        return None if v & mode_bit else (
            f"drive mode {c.mode} supported (0x6502 bit {mode_bit.bit_length() - 1}), "
            f"but got 0x{v:08X}")

    def mode_shown(v: int) -> str | None:
        v = v - 256 if v > 127 else v
        return None if v == mode_value else f"mode {mode_value}, but got {v}"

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
    steps += _pdo_steps(c)
    steps.append(_write("0x1005 COB-ID SYNC", 0x1005, 0, c.sync_cob_id))
    steps.append(_write("0x1017 producer heartbeat time", 0x1017, 0,
                        round(c.heartbeat_period * 1000)))
    steps.append(_write("0x6060 modes of operation", 0x6060, 0, mode_value & 0xFF))
    if c.mode == "pv":
        acc = round(c.profile_acceleration / c.velocity_unit)
        steps.append(_write("0x6083 profile acceleration", 0x6083, 0, acc))
        steps.append(_write("0x6084 profile deceleration", 0x6084, 0, acc))
    steps += [
        Step("read", "0x6061 modes of operation display", 0x6061, 0, check=mode_shown),
        Step("read", "0x6076 motor rated torque", 0x6076, 0, check=torque,
             store="rated_torque"),
        Step("read", "0x6041 statusword", 0x6041, 0, store="statusword"),
        Step("nmt", "NMT start remote node", value=0x01),
        Step("operational", "heartbeat in state OPERATIONAL"),
    ]
    return steps
