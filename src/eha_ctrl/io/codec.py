"""Strict DBC codec with SI units at the API boundary.

The DBC carries engineering units (rpm, bar, mm, ...). This module is the one place where
they are converted: :data:`SI` maps a DBC unit to its SI unit and factor, so that
``value_si = value_dbc * factor``. Units not listed are SI already (m, m/s, N, N*m, V, A, s)
or dimensionless ("-").

>>> codec = Codec()
>>> data = codec.encode("SENS_Motion", {"Motion_Crc": 0, "Motion_Counter": 0,
...                                     "Motion_RodPosition": 0.25, "Motion_Force": -1000.0})
>>> codec.decode(0x230, data)[1]["Motion_RodPosition"]
0.25
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import cantools
import cantools.database
from cantools.database.can import Message

import can_db
from eha_ctrl.errors import ProtocolError

#: DBC unit -> (SI unit, factor): value_si = value_dbc * factor.
SI: dict[str, tuple[str, float]] = {
    "rpm": ("rad/s", 2.0 * math.pi / 60.0),
    "bar": ("Pa", 1.0e5),
    "mm": ("m", 1.0e-3),
}

Value = float | int


@dataclass(frozen=True)
class SignalInfo:
    """What the codec knows about one signal, in SI units."""

    name: str
    message: str
    frame_id: int
    unit: str  #: SI unit ("-" for dimensionless)
    factor: float  #: value_si = value_dbc * factor
    minimum: float  #: [unit]
    maximum: float  #: [unit]
    resolution: float  #: one raw step [unit]
    is_integer: bool  #: scale 1, offset 0: decoded as int


def _bound(msg: Message, signal: str, value: float | None) -> float:
    if value is None:
        raise ProtocolError(
            f"codec: frame 0x{msg.frame_id:03X} {msg.name}: expected a [min|max] range for "
            f"{signal}, but got none"
        )
    return float(value)


def si_unit(dbc_unit: str | None) -> tuple[str, float]:
    """SI unit and factor for a DBC unit (``value_si = value_dbc * factor``)."""
    unit = dbc_unit or "-"
    return SI.get(unit, (unit, 1.0))


@functools.lru_cache(maxsize=1)
def _packaged_db() -> cantools.database.Database:
    return can_db.load_database()


class Codec:
    """Encode and decode the frames of one DBC, values in SI units.

    ``db`` defaults to the packaged database (:func:`can_db.load_database`), parsed once
    per process and shared by every default codec (nothing here changes a database).
    """

    def __init__(self, db: cantools.database.Database | None = None) -> None:
        if db is None:
            db = _packaged_db()
        self.db = db
        self._by_name: dict[str, Message] = {m.name: m for m in db.messages}
        self._by_id: dict[int, Message] = {m.frame_id: m for m in db.messages}
        self.signals: dict[str, SignalInfo] = {}
        for m in db.messages:
            for s in m.signals:
                unit, factor = si_unit(s.unit)
                self.signals[s.name] = SignalInfo(
                    name=s.name,
                    message=m.name,
                    frame_id=m.frame_id,
                    unit=unit,
                    factor=factor,
                    minimum=_bound(m, s.name, s.minimum) * factor,
                    maximum=_bound(m, s.name, s.maximum) * factor,
                    resolution=float(s.scale) * factor,
                    is_integer=(s.scale == 1 and s.offset == 0 and not s.is_float),
                )

    def message(self, name_or_id: str | int) -> Message:
        """The cantools message for a name or a frame ID; unknown ones raise ProtocolError."""
        try:
            if isinstance(name_or_id, str):
                return self._by_name[name_or_id]
            return self._by_id[name_or_id]
        except KeyError:
            what = name_or_id if isinstance(name_or_id, str) else f"0x{name_or_id:03X}"
            raise ProtocolError(f"codec: expected a message of the DBC, but got {what!r}") from None

    def to_dbc(self, signal: str, value_si: Value) -> Value:
        """Convert one SI value to the DBC unit of ``signal``."""
        info = self.signals[signal]
        if info.factor == 1.0:
            return value_si
        v = value_si / info.factor
        # Undo the last-ulp error of the division so that a bound in SI maps onto the DBC bound.
        lo, hi = info.minimum / info.factor, info.maximum / info.factor
        for bound in (lo, hi):
            if abs(v - bound) <= 1e-9 * max(1.0, abs(bound)):
                return bound
        return v

    def encode(self, name: str, signals: Mapping[str, Value]) -> bytes:
        """Encode every signal of message ``name`` from SI values (strict: all present, in range).

        Unknown or missing signals and values out of the DBC range raise ProtocolError
        naming the frame ID.
        """
        msg = self.message(name)
        known = {s.name for s in msg.signals}
        extra = set(signals) - known
        missing = known - set(signals)
        if extra or missing:
            raise ProtocolError(
                f"codec: frame 0x{msg.frame_id:03X} {msg.name}: expected signals {sorted(known)}, "
                f"but got unknown {sorted(extra)} and missing {sorted(missing)}"
            )
        dbc_values = {k: self.to_dbc(k, v) for k, v in signals.items()}
        try:
            return bytes(msg.encode(dbc_values, scaling=True, padding=False, strict=True))
        except (cantools.database.EncodeError, ValueError, TypeError, OverflowError) as exc:
            raise ProtocolError(f"codec: frame 0x{msg.frame_id:03X} {msg.name}: {exc}") from exc

    def decode(self, frame_id: int, data: bytes | bytearray) -> tuple[str, dict[str, Value]]:
        """Decode a frame into (message name, {signal: SI value}).

        An unknown ID or a data length other than the DBC's raises ProtocolError.
        Enumerations are returned as their integers (names: ``message(...).signals``' choices).
        """
        msg = self.message(frame_id)
        if len(data) != msg.length:
            raise ProtocolError(
                f"codec: frame 0x{frame_id:03X} {msg.name}: expected {msg.length} data bytes, "
                f"but got {len(data)}"
            )
        try:
            raw = msg.decode(bytes(data), decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError) as exc:  # pragma: no cover
            raise ProtocolError(f"codec: frame 0x{frame_id:03X} {msg.name}: {exc}") from exc
        if not isinstance(raw, dict):  # pragma: no cover - no container messages in the DBC
            raise ProtocolError(f"codec: frame 0x{frame_id:03X} {msg.name}: container frame")
        out: dict[str, Value] = {}
        for k, v in raw.items():
            if not isinstance(v, int | float):  # pragma: no cover - decode_choices=False
                raise ProtocolError(f"codec: frame 0x{frame_id:03X}: {k}: non-numeric {v!r}")
            factor = self.signals[k].factor
            out[k] = v * factor if factor != 1.0 else v
        return msg.name, out

    def in_range(self, signal: str, value_si: Value) -> bool:
        """True if ``value_si`` is within the DBC's [min, max] of ``signal`` (+- half a step)."""
        info = self.signals[signal]
        slack = 0.5 * info.resolution
        return info.minimum - slack <= value_si <= info.maximum + slack

    def clip(self, signal: str, value_si: float) -> float:
        """``value_si`` clipped to the DBC's [min, max] of ``signal``."""
        info = self.signals[signal]
        return min(info.maximum, max(info.minimum, value_si))
