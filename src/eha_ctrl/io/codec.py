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

Speed: a frame of the 1 kHz loop must cost a few microseconds, not the tens of
microseconds of ``Message.encode(strict=True)`` and ``Message.decode``, whose time goes
into re-checking the message's structure and the values on every call. :class:`Codec`
therefore keeps one plan per message (:class:`_Plan`), built from cantools' own objects:
the message's precompiled bitstruct formats (``bitstruct.c`` when present, as cantools
picks them) and each signal's conversion. :meth:`Codec.encode` and :meth:`Codec.decode`
run on the plan and produce the same bytes and values as cantools
(``tests/io/test_fast_codec.py`` checks this for every message over random values).
Whatever the plan does not cover exactly (a value that is not a plain number or is out of
its DBC range, a missing or unknown signal, a multiplexed or container message) takes
cantools' strict path, which encodes it or raises as before.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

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
_NUMBER = (int, float)  # what cantools encodes as a number (bool and numpy floats included)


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


@dataclass(frozen=True)
class _Plan:
    """Encoding and decoding of one plain (not multiplexed, not container) message, made of
    cantools' own objects: its signals in cantools' order, their conversions and the
    message's compiled bitstruct formats (``Message._codecs``)."""

    msg: Message
    names: frozenset[str]
    #: the signals in SI units already (factor 1): (name, cantools' strict limits
    #: minimum - |scale| * 1e-6 and maximum + |scale| * 1e-6 [DBC unit], cantools' scaled ->
    #: raw conversion; the builtin ``round`` for an integer identity conversion, which is
    #: what that conversion does)
    encode: tuple[tuple[str, float, float, Any], ...]
    #: the others: (name, SI factor, the DBC minimum and its snapping tolerance and the
    #: maximum and its tolerance as :meth:`Codec.to_dbc` computes them, the strict limits,
    #: the conversion)
    encode_si: tuple[tuple[str, float, float, float, float, float, float, float, Any], ...]
    #: (name, cantools' raw -> scaled conversion, SI factor) per signal in cantools' order;
    #: no conversion for an identity one in SI units (it returns the raw value)
    decode: tuple[tuple[str, Any, float], ...]
    big: Any  #: the big-endian format, None when no signal is big-endian
    little: Any  #: the little-endian format, None when no signal is little-endian
    #: (name, lowest, highest SI value) per signal: :meth:`Codec.in_range`'s limits
    ranges: tuple[tuple[str, float, float], ...]


def _plan(msg: Message, infos: Mapping[str, SignalInfo]) -> _Plan | None:
    """The plan of ``msg``, or None where only cantools' own path is exact."""
    codecs = getattr(msg, "_codecs", None)
    if msg.is_container or not isinstance(codecs, dict) or codecs.get("multiplexers"):
        return None
    signals = tuple(codecs.get("signals", ()))
    formats = codecs.get("formats")
    if formats is None or [s.name for s in signals] != [s.name for s in msg.signals]:
        return None
    enc, enc_si, dec = [], [], []
    for s in signals:
        info = infos[s.name]
        conv = s.conversion
        identity = type(conv).__name__ == "IdentityConversion"
        tol = abs(conv.scale) * 1e-6
        lo = -math.inf if s.minimum is None else s.minimum - tol
        hi = math.inf if s.maximum is None else s.maximum + tol
        to_raw = round if identity and not conv.is_float else conv.numeric_scaled_to_raw
        if info.factor == 1.0:
            enc.append((s.name, lo, hi, to_raw))
        else:
            snap_lo, snap_hi = info.minimum / info.factor, info.maximum / info.factor
            enc_si.append((s.name, info.factor, snap_lo, 1e-9 * max(1.0, abs(snap_lo)),
                           snap_hi, 1e-9 * max(1.0, abs(snap_hi)), lo, hi, to_raw))
        plain = identity and info.factor == 1.0
        dec.append((s.name, None if plain else conv.raw_to_scaled, info.factor))
    big = [s for s in signals if s.byte_order == "big_endian"]
    ranges = []
    for s in signals:
        info = infos[s.name]
        slack = 0.5 * info.resolution
        ranges.append((s.name, info.minimum - slack, info.maximum + slack))
    return _Plan(
        msg=msg, names=frozenset(s.name for s in signals), encode=tuple(enc),
        encode_si=tuple(enc_si), decode=tuple(dec),
        big=formats.big_endian if big else None,
        little=formats.little_endian if len(big) < len(signals) else None,
        ranges=tuple(ranges))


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
        self._plans: dict[str, _Plan] = {}
        for m in db.messages:
            plan = _plan(m, self.signals)
            if plan is not None:
                self._plans[m.name] = plan
        self._plans_by_id: dict[int, _Plan] = {p.msg.frame_id: p for p in self._plans.values()}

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
        plan = self._plans.get(name)
        if plan is not None and signals.keys() == plan.names:
            data = self._encode_plan(plan, signals)
            if data is not None:
                return data
        return self._encode_strict(name, signals)

    def _encode_plan(self, plan: _Plan, signals: Mapping[str, Value]) -> bytes | None:
        """``signals`` encoded on the plan; None if a value needs cantools' strict path.

        What cantools' ``encode_data`` does for numbers: each value through its signal's
        ``numeric_scaled_to_raw``, the raw values packed by the message's big- and
        little-endian formats, the two ORed.
        """
        raw: dict[str, int | float] = {}
        for name, lo, hi, to_raw in plan.encode:
            v = signals[name]
            if not isinstance(v, _NUMBER) or not lo <= v <= hi:  # NaN fails too
                return None  # cantools' strict range check decides
            raw[name] = to_raw(v)
        for name, factor, snap_lo, tol_lo, snap_hi, tol_hi, lo, hi, to_raw in plan.encode_si:
            v = signals[name]
            if not isinstance(v, _NUMBER):
                return None
            v = v / factor  # as to_dbc
            if abs(v - snap_lo) <= tol_lo:
                v = snap_lo
            elif abs(v - snap_hi) <= tol_hi:
                v = snap_hi
            if not lo <= v <= hi:
                return None
            raw[name] = to_raw(v)
        try:
            packed = 0
            if plan.big is not None:
                packed = int.from_bytes(plan.big.pack(raw), "big")
            if plan.little is not None:
                packed |= int.from_bytes(plan.little.pack(raw), "little")
            return packed.to_bytes(plan.msg.length, "big")
        except Exception:  # the strict path raises it with its message
            return None

    def _encode_strict(self, name: str, signals: Mapping[str, Value]) -> bytes:
        """:meth:`encode` through cantools' ``Message.encode(strict=True)``."""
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
        plan = self._plans_by_id.get(frame_id)
        if plan is not None and len(data) == plan.msg.length:
            out = self._decode_plan(plan, data)
            if out is not None:
                return plan.msg.name, out
        return self._decode_strict(frame_id, data)

    @staticmethod
    def _decode_plan(plan: _Plan, data: bytes | bytearray) -> dict[str, Value] | None:
        """``data`` decoded on the plan (as cantools' ``decode_data``); None on an error."""
        b = bytes(data)
        try:
            raw = plan.little.unpack(b[::-1]) if plan.little is not None else {}
            if plan.big is not None:
                raw.update(plan.big.unpack(b))
        except Exception:  # the strict path raises it with its message
            return None
        out: dict[str, Value] = {}
        for k, to_scaled, factor in plan.decode:
            if to_scaled is None:
                out[k] = raw[k]
            else:
                v = to_scaled(raw[k], False)
                out[k] = v * factor if factor != 1.0 else v
        return out

    def _decode_strict(self, frame_id: int,
                       data: bytes | bytearray) -> tuple[str, dict[str, Value]]:
        """:meth:`decode` through cantools' ``Message.decode``."""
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

    def ranges(self, frame_id: int) -> tuple[tuple[str, float, float], ...] | None:
        """(signal, lowest, highest SI value) of :meth:`in_range` for every signal of the
        message ``frame_id`` (None: not a planned message, use :meth:`in_range`)."""
        plan = self._plans_by_id.get(frame_id)
        return None if plan is None else plan.ranges

    def in_range(self, signal: str, value_si: Value) -> bool:
        """True if ``value_si`` is within the DBC's [min, max] of ``signal`` (+- half a step)."""
        info = self.signals[signal]
        slack = 0.5 * info.resolution
        return info.minimum - slack <= value_si <= info.maximum + slack

    def clip(self, signal: str, value_si: float) -> float:
        """``value_si`` clipped to the DBC's [min, max] of ``signal``."""
        info = self.signals[signal]
        return min(info.maximum, max(info.minimum, value_si))
