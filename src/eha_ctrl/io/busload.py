"""Worst-case bus load of the DBC at its cycle times.

Frame lengths are counted in bit times with worst-case bit stuffing.

Classic CAN (ISO 11898-1, base or extended format), one bit rate::

    bits = 8n + 44 (+ 20 extended) + floor((34 (+20) + 8n - 1) / 4) + 3 (interframe space)

CAN FD (ISO 11898-1:2015, with stuff-bit count), split into two phases:

* nominal rate: SOF, identifier, RRS/IDE/FDF/res/BRS (17 bits base, 36 extended) with their
  dynamic stuff bits, then CRC delimiter, ACK slot, ACK delimiter, EOF and interframe space
  (13 bits);
* data rate (only if BRS is set; otherwise everything runs at the nominal rate): ESI, DLC,
  data bytes with the rest of the dynamic stuff bits, the stuff-bit count (4 bits), the CRC
  (17 bits up to 16 data bytes, 21 above) and its fixed stuff bits (one before the first bit of
  the stuff count and one after every 4 bits: 6 for CRC17, 7 for CRC21).

Dynamic stuffing can insert at most one bit per 4 bits after the first one, so a field of
``k`` bits gets at most ``floor((k - 1) / 4)`` stuff bits. The load of a phase is the time
its bits occupy per second divided by one second; the two phases add up to the bus load.

>>> frame_bits(8, fd=False)
(135, 0)
>>> frame_bits(8, fd=True, brs=True)
(34, 113)
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import cantools.database

import can_db
from eha_ctrl.errors import ProtocolError

#: CAN FD data lengths a DLC can express [byte].
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)

#: Share of a phase's bit rate the default set-up may use.
LOAD_LIMIT = 0.50


def _stuff(k: int) -> int:
    """Worst-case number of dynamic stuff bits in a stuffed field of ``k`` bits."""
    return (k - 1) // 4 if k > 0 else 0


def frame_bits(
    n_bytes: int, *, fd: bool, brs: bool = True, extended: bool = False
) -> tuple[int, int]:
    """Worst-case length of one frame in bit times: (nominal-rate bits, data-rate bits).

    ``n_bytes`` is the data length [byte]; for CAN FD it must be a valid FD length.
    Classic frames and FD frames without BRS have no data-rate bits.
    """
    if fd:
        if n_bytes not in FD_LENGTHS:
            raise ProtocolError(
                f"busload: expected a CAN FD data length {FD_LENGTHS}, but got {n_bytes}"
            )
        arb = 36 if extended else 17  # SOF + ID (+SRR/IDE/ID ext) + RRS/IDE/FDF/res/BRS
        ctrl_data = 1 + 4 + 8 * n_bytes  # ESI, DLC, data
        stuff_total = _stuff(arb + ctrl_data)
        stuff_arb = _stuff(arb)
        crc = 17 if n_bytes <= 16 else 21
        fixed = 6 if crc == 17 else 7
        data = ctrl_data + (stuff_total - stuff_arb) + 4 + crc + fixed
        tail = 1 + 1 + 1 + 7 + 3  # CRC delimiter, ACK slot, ACK delimiter, EOF, IFS
        nominal = arb + stuff_arb + tail
        if not brs:
            return nominal + data, 0
        return nominal, data
    if not 0 <= n_bytes <= 8:
        raise ProtocolError(f"busload: expected a classic CAN data length 0..8, but got {n_bytes}")
    stuffed = (54 if extended else 34) + 8 * n_bytes
    return stuffed + _stuff(stuffed) + 13, 0  # +13: CRC delim, ACK, EOF (10), IFS 3


@dataclass(frozen=True)
class MessageLoad:
    """Worst-case load of one cyclic message."""

    name: str
    frame_id: int
    length: int  #: data length [byte]
    cycle_time: float  #: [s]
    nominal_bits: int  #: per frame, at the nominal bit rate [bit]
    data_bits: int  #: per frame, at the data bit rate [bit]
    nominal_load: float  #: share of the nominal phase [-]
    data_load: float  #: share of the data phase [-]

    @property
    def load(self) -> float:
        """Share of bus time this message occupies [-]."""
        return self.nominal_load + self.data_load


@dataclass(frozen=True)
class BusLoad:
    """Worst-case load of a whole database."""

    nominal_rate: float  #: [bit/s]
    data_rate: float  #: [bit/s]
    messages: tuple[MessageLoad, ...]

    @property
    def nominal_load(self) -> float:
        """Bus time share spent at the nominal bit rate [-]."""
        return sum(m.nominal_load for m in self.messages)

    @property
    def data_load(self) -> float:
        """Bus time share spent at the data bit rate [-]."""
        return sum(m.data_load for m in self.messages)

    @property
    def total(self) -> float:
        """Share of bus time occupied [-] (nominal + data phase)."""
        return self.nominal_load + self.data_load

    @property
    def frames_per_second(self) -> float:
        """Frames per second [1/s]."""
        return sum(1.0 / m.cycle_time for m in self.messages)


def bus_rates(db: cantools.database.Database) -> tuple[float, float]:
    """Nominal and data bit rates [bit/s] from the DBC attributes Baudrate and BaudrateCANFD."""
    attrs = db.dbc.attributes if db.dbc is not None else {}
    try:
        nominal = float(attrs["Baudrate"].value)
    except KeyError:
        raise ProtocolError(
            "busload: expected a 'Baudrate' attribute in the DBC, but got none"
        ) from None
    data = float(attrs["BaudrateCANFD"].value) if "BaudrateCANFD" in attrs else nominal
    return nominal, data


def bus_load(
    db: cantools.database.Database,
    nominal_rate: float | None = None,
    data_rate: float | None = None,
    messages: Iterable[str] | None = None,
) -> BusLoad:
    """Worst-case load of the cyclic messages of ``db`` at their GenMsgCycleTime.

    ``nominal_rate`` / ``data_rate`` [bit/s] default to the DBC's bus attributes;
    ``messages`` selects message names (default: every message). A message with no cycle
    time raises :class:`ProtocolError`.
    """
    nom_db, dat_db = bus_rates(db)
    nominal = float(nominal_rate or nom_db)
    data = float(data_rate or dat_db)
    wanted = None if messages is None else set(messages)
    rows = []
    for msg in db.messages:
        if wanted is not None and msg.name not in wanted:
            continue
        if not msg.cycle_time:
            raise ProtocolError(
                f"busload: frame 0x{msg.frame_id:03X} {msg.name}: expected GenMsgCycleTime > 0, "
                f"but got {msg.cycle_time!r}"
            )
        period = msg.cycle_time / 1000.0
        brs = True
        if msg.dbc is not None and "CANFD_BRS" in msg.dbc.attributes:
            brs = str(msg.dbc.attributes["CANFD_BRS"].value) == "1"
        nb, db_bits = frame_bits(msg.length, fd=msg.is_fd, brs=brs, extended=msg.is_extended_frame)
        rows.append(
            MessageLoad(
                name=msg.name,
                frame_id=msg.frame_id,
                length=msg.length,
                cycle_time=period,
                nominal_bits=nb,
                data_bits=db_bits,
                nominal_load=nb / nominal / period,
                data_load=db_bits / data / period,
            )
        )
    if wanted is not None and len(rows) != len(wanted):
        missing = sorted(wanted - {r.name for r in rows})
        raise ProtocolError(f"busload: expected messages of the DBC, but got unknown {missing}")
    return BusLoad(nominal_rate=nominal, data_rate=data, messages=tuple(rows))


def format_table(load: BusLoad) -> str:
    """A plain-text table: per message and total, % of bus time in each phase."""
    lines = [
        f"Worst-case bus load, nominal {load.nominal_rate / 1e6:g} Mbit/s, "
        f"data {load.data_rate / 1e6:g} Mbit/s",
        f"{'message':<18} {'id':>5} {'len':>3} {'cycle':>7} {'bits nom':>8} {'bits dat':>8} "
        f"{'nom %':>6} {'dat %':>6} {'total %':>7}",
    ]
    for m in load.messages:
        lines.append(
            f"{m.name:<18} 0x{m.frame_id:03X} {m.length:>3} {m.cycle_time * 1e3:>5.1f}ms "
            f"{m.nominal_bits:>8} {m.data_bits:>8} {100 * m.nominal_load:>6.2f} "
            f"{100 * m.data_load:>6.2f} {100 * m.load:>7.2f}"
        )
    lines.append(
        f"{'total':<18} {'':>5} {'':>3} {load.frames_per_second:>5.0f}/s {'':>8} {'':>8} "
        f"{100 * load.nominal_load:>6.2f} {100 * load.data_load:>6.2f} {100 * load.total:>7.2f}"
    )
    lines.append(
        f"limit {100 * LOAD_LIMIT:.0f} % of bus time: "
        + ("OK" if load.total <= LOAD_LIMIT else "EXCEEDED")
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the worst-case bus load of the packaged DBC; exit status 1 above the limit."""
    ap = argparse.ArgumentParser(prog="python -m eha_ctrl.io.busload", description=main.__doc__)
    ap.add_argument("--nominal", type=float, default=None, help="nominal bit rate [bit/s]")
    ap.add_argument("--data", type=float, default=None, help="data-phase bit rate [bit/s]")
    args = ap.parse_args(argv)
    load = bus_load(can_db.load_database(), args.nominal, args.data)
    print(format_table(load))
    return 0 if load.total <= LOAD_LIMIT and math.isfinite(load.total) else 1


if __name__ == "__main__":
    sys.exit(main())
