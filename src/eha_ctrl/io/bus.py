"""Open a python-can bus with errors that say what to do."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import can

from eha_ctrl.errors import BusError

_HINTS = {
    "socketcan": (
        "on Linux create it with 'ip link add dev {ch} type vcan && ip link set {ch} mtu 72 up' "
        "(virtual) or configure the adapter with 'ip link set {ch} type can bitrate 1000000 "
        "dbitrate 5000000 fd on'; a kernel without CAN support runs scripts/test-vcan in a VM"
    ),
    "udp_multicast": "needs msgpack; run it only inside a private network namespace",
}


def _check_socketcan(where: str, channel: str, fd: bool) -> None:
    """Name the usual SocketCAN set-up mistakes before python-can reports an errno."""
    sys_net = Path("/sys/class/net")
    if not sys_net.is_dir():
        return  # not Linux: let python-can report
    iface = sys_net / channel
    hint = _HINTS["socketcan"].format(ch=channel)
    if not iface.exists():
        raise BusError(f"{where}: expected an existing network interface {channel!r}, but got "
                       f"none; {hint}")
    try:
        mtu = int((iface / "mtu").read_text())
    except (OSError, ValueError):
        return
    if fd and mtu != 72:
        raise BusError(f"{where}: expected a CAN FD interface (MTU 72), but got MTU {mtu}; {hint}")


def open_bus(
    interface: str,
    channel: str | int,
    *,
    fd: bool = True,
    bitrate: int | None = None,
    data_bitrate: int | None = None,
    **kwargs: Any,
) -> can.BusABC:
    """Open ``can.Bus(interface=..., channel=..., fd=...)``.

    ``bitrate`` / ``data_bitrate`` [bit/s] are passed only when given (socketcan takes its
    bit rates from ``ip link``, not from here). Further keyword arguments go to ``can.Bus``.
    Any failure raises :class:`BusError` naming interface and channel, with a hint.
    """
    opts: dict[str, Any] = dict(kwargs)
    if bitrate is not None:
        opts["bitrate"] = int(bitrate)
    if data_bitrate is not None:
        if not fd:
            raise BusError("open_bus: expected fd=True with data_bitrate, but got fd=False")
        opts["data_bitrate"] = int(data_bitrate)
    where = f"open_bus(interface={interface!r}, channel={channel!r}, fd={fd})"
    if interface == "socketcan":
        _check_socketcan(where, str(channel), fd)
    if interface not in can.VALID_INTERFACES:
        raise BusError(
            f"{where}: expected one of {sorted(can.VALID_INTERFACES)}, but got {interface!r}"
        )
    try:
        return can.Bus(interface=interface, channel=channel, fd=fd, **opts)
    except (can.CanError, OSError, ImportError, ValueError, TypeError) as exc:
        hint = _HINTS.get(interface, "")
        hint = ("; " + hint.format(ch=channel)) if hint else ""
        raise BusError(
            f"{where}: expected an open bus, but got {type(exc).__name__}: {exc}{hint}"
        ) from exc


def open_buses(
    interface: str, channel: str, *, drive_interface: str = "", drive_channel: str = "",
    valve_interface: str = "", valve_channel: str = "",
) -> tuple[can.BusABC, can.BusABC | None, can.BusABC | None]:
    """(machine bus, drive bus or None, valve bus or None), all CAN FD capable.

    The drive bus is opened where ``drive_channel`` is given, on ``drive_interface`` or
    else ``interface``; the valve bus where ``valve_channel`` is given, on
    ``valve_interface``, else the drive interface, else ``interface``. If one fails, those
    already open are shut down before the :class:`BusError` propagates.
    """
    bus = open_bus(interface, channel, fd=True)
    opened = [bus]
    try:
        dbus = vbus = None
        if drive_channel:
            dbus = open_bus(drive_interface or interface, drive_channel, fd=True)
            opened.append(dbus)
        if valve_channel:
            vbus = open_bus(valve_interface or drive_interface or interface, valve_channel,
                            fd=True)
            opened.append(vbus)
    except BusError:
        for b in opened:
            b.shutdown()
        raise
    return bus, dbus, vbus


def add_bus_arguments(parser: Any, *, interface: str | None = None,
                      channel: str | None = None, note: str = "") -> None:
    """The bus options every process on the bus takes (``argparse`` parser): the project's
    bus (``--interface``/``--channel``, with these defaults) and the drive and valve buses
    of the CiA 402 and mapped devices (default: the one before). ``note`` ends the first
    two helps, e.g. " (overrides the config)"."""
    parser.add_argument("--interface", default=interface, help=f"python-can interface{note}")
    parser.add_argument("--channel", default=channel, help=f"bus channel{note}")
    parser.add_argument("--drive-interface",
                        help="the drive bus's interface (default: --interface)")
    parser.add_argument("--drive-channel", help="a separate bus for the CiA 402 / mapped drives")
    parser.add_argument("--valve-interface", help="the valve bus's interface")
    parser.add_argument("--valve-channel", help="a bus of its own for the mapped valve driver")
