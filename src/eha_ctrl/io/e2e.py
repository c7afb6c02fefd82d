"""End-to-end protection: 4-bit alive counter and CRC-8/SAE-J1850 over data ID + payload.

The layout is fixed by the DBC (see its network comment): a protected message has the
attribute ``EhaE2EDataId`` (16 bit, non-zero), an 8-bit signal ``*_Crc`` in byte 0 and a
4-bit signal ``*_Counter``. The CRC (poly 0x1D, init 0xFF, final XOR 0xFF, as in AUTOSAR E2E
profile 1) runs over the data ID (low byte, high byte) and every frame byte except byte 0.

A receiver accepts a frame only if its CRC is right and its counter is the previous accepted
one plus 1 (mod 16). A repeated counter means "no new data" and a jump means lost frames;
both are dropped and counted. After a jump the reference moves to the received counter, so
the next consecutive frame is accepted again.

>>> e2e = E2E()
>>> data = e2e.protect("CTRL_InverterCmd", {"InvCmd_Enable": 1, "InvCmd_SpeedReq": 100.0,
...                                         "InvCmd_TorqueLimit": 50.0}, counter=3)
>>> rx = E2EReceiver(e2e)
>>> rx.accept(0x100, data), rx.accept(0x100, data)
(<Verdict.OK: 'ok'>, <Verdict.REPEAT: 'repeat'>)
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

from crccheck.crc import Crc

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.codec import Codec, Value

COUNTER_MODULO = 16


class Verdict(enum.Enum):
    """Outcome of an end-to-end check."""

    OK = "ok"
    CRC = "crc"  #: CRC mismatch
    REPEAT = "repeat"  #: counter equal to the last accepted one
    JUMP = "jump"  #: counter advanced by more than one
    LENGTH = "length"  #: data length differs from the DBC
    UNPROTECTED = "unprotected"  #: the message has no E2E layout (not checked)


@dataclass(frozen=True)
class Layout:
    """Where the E2E fields of one message are."""

    name: str
    frame_id: int
    length: int  #: [byte]
    data_id: int
    crc_signal: str
    counter_signal: str
    crc_byte: int  #: index of the CRC byte
    counter_bit: int  #: LSB position of the counter (little-endian bit numbering)


# CRC-8/SAE-J1850: poly 0x1D, init 0xFF, not reflected, final XOR 0xFF (crccheck's
# Crc8SaeJ1850; the tests compare with it). Its bitwise per-byte loop costs ~18 µs per
# frame, so the byte-wise table (register update for one byte from 0) is built from
# crccheck's generic Crc once and used here (~1 µs per frame).
_POLY, _INIT, _XOROUT = 0x1D, 0xFF, 0xFF
_TABLE = tuple(int(Crc(8, _POLY).calc([i])) for i in range(256))


def crc8(data_id: int, payload: bytes) -> int:
    """CRC-8/SAE-J1850 over the data ID (low byte first) followed by ``payload``.

    >>> hex(crc8(0x3231, b"3456789"))  # the catalogue check string "123456789"
    '0x4b'
    """
    c = _INIT
    t = _TABLE
    c = t[c ^ (data_id & 0xFF)]
    c = t[c ^ ((data_id >> 8) & 0xFF)]
    for b in payload:
        c = t[c ^ b]
    return c ^ _XOROUT


def _layout(codec: Codec, name: str) -> Layout | None:
    msg = codec.message(name)
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    data_id = int(attrs["EhaE2EDataId"].value) if "EhaE2EDataId" in attrs else 0
    if data_id == 0:
        return None
    crcs = [s for s in msg.signals if s.name.endswith("_Crc")]
    ctrs = [s for s in msg.signals if s.name.endswith("_Counter")]
    where = f"e2e: frame 0x{msg.frame_id:03X} {msg.name}"
    if len(crcs) != 1 or len(ctrs) != 1:
        raise ProtocolError(f"{where}: expected one *_Crc and one *_Counter signal, but got "
                            f"{[s.name for s in crcs + ctrs]}")
    crc, ctr = crcs[0], ctrs[0]
    if crc.length != 8 or crc.start % 8 or crc.byte_order != "little_endian" or crc.is_signed:
        raise ProtocolError(f"{where}: expected an unsigned byte-aligned 8-bit CRC, but got "
                            f"start {crc.start} length {crc.length}")
    if ctr.length != 4 or ctr.byte_order != "little_endian" or ctr.is_signed:
        raise ProtocolError(f"{where}: expected an unsigned 4-bit counter, but got "
                            f"length {ctr.length}")
    return Layout(msg.name, msg.frame_id, msg.length, data_id, crc.name, ctr.name,
                  crc.start // 8, ctr.start)


class E2E:
    """Protect and check frames of the E2E-protected messages of a DBC."""

    def __init__(self, codec: Codec | None = None) -> None:
        self.codec = codec if codec is not None else Codec()
        self.layouts: dict[int, Layout] = {}
        for m in self.codec.db.messages:
            lay = _layout(self.codec, m.name)
            if lay is not None:
                self.layouts[lay.frame_id] = lay
        self._by_name = {lay.name: lay for lay in self.layouts.values()}

    def layout(self, name: str) -> Layout:
        """The E2E layout of message ``name``; an unprotected message raises ProtocolError."""
        try:
            return self._by_name[name]
        except KeyError:
            raise ProtocolError(
                f"e2e: expected an E2E-protected message, but got {name!r}"
            ) from None

    def is_protected(self, frame_id: int) -> bool:
        """True if frames with this ID carry counter + CRC."""
        return frame_id in self.layouts

    def protect(self, msg_name: str, signals: Mapping[str, Value], counter: int) -> bytes:
        """Encode ``signals`` (SI, without CRC and counter) with ``counter`` mod 16 and the CRC."""
        lay = self.layout(msg_name)
        values = dict(signals)
        for k in (lay.crc_signal, lay.counter_signal):
            if k in values:
                raise ProtocolError(f"e2e: frame 0x{lay.frame_id:03X} {lay.name}: expected no "
                                    f"value for {k} (set by protect), but got {values[k]!r}")
        values[lay.crc_signal] = 0
        values[lay.counter_signal] = counter % COUNTER_MODULO
        data = self.codec.encode(msg_name, values)
        if lay.crc_byte == 0:  # the DBC's layout: the CRC first, the rest as encoded
            return bytes((crc8(lay.data_id, data[1:]),)) + data[1:]
        out = bytearray(data)
        out[lay.crc_byte] = self._crc(lay, out)
        return bytes(out)

    def seal(self, frame_id: int, data: bytes | bytearray, counter: int) -> bytes:
        """Set counter and CRC in already encoded ``data`` (used for periodic re-sends)."""
        lay = self.layouts[frame_id]
        out = bytearray(data)
        byte, bit = divmod(lay.counter_bit, 8)
        out[byte] = (out[byte] & ~(0xF << bit) & 0xFF) | ((counter % COUNTER_MODULO) << bit)
        out[lay.crc_byte] = self._crc(lay, out)
        return bytes(out)

    @staticmethod
    def _crc(lay: Layout, data: bytes | bytearray) -> int:
        i = lay.crc_byte
        return crc8(lay.data_id, data[1:] if i == 0 else bytes(data[:i]) + bytes(data[i + 1:]))

    def counter_of(self, frame_id: int, data: bytes | bytearray) -> int:
        """The alive counter in ``data``."""
        byte, bit = divmod(self.layouts[frame_id].counter_bit, 8)
        return (data[byte] >> bit) & 0xF

    def check(
        self, frame_id: int, data: bytes | bytearray, last_counter: int | None
    ) -> tuple[Verdict, int | None]:
        """Pure check of one frame against the last accepted counter (None: accept any).

        Returns the verdict and the counter reference to keep afterwards.
        """
        lay = self.layouts.get(frame_id)
        if lay is None:
            return Verdict.UNPROTECTED, last_counter
        if len(data) != lay.length:
            return Verdict.LENGTH, last_counter
        if data[lay.crc_byte] != self._crc(lay, data):
            return Verdict.CRC, last_counter
        byte, bit = divmod(lay.counter_bit, 8)
        ctr = (data[byte] >> bit) & 0xF
        if last_counter is None:
            return Verdict.OK, ctr
        delta = (ctr - last_counter) % COUNTER_MODULO
        if delta == 0:
            return Verdict.REPEAT, last_counter
        if delta != 1:
            return Verdict.JUMP, ctr
        return Verdict.OK, ctr


class E2EReceiver:
    """Stateful receiver side: keeps the last accepted counter per frame ID and counts verdicts."""

    def __init__(self, e2e: E2E | None = None) -> None:
        self.e2e = e2e if e2e is not None else E2E()
        self._last: dict[int, int | None] = {}
        #: verdict counts per frame ID
        self.counts: dict[int, Counter[Verdict]] = {}

    def accept(self, frame_id: int, data: bytes | bytearray) -> Verdict:
        """Check one received frame; only :attr:`Verdict.OK` (or UNPROTECTED) may be used."""
        verdict, ref = self.e2e.check(frame_id, data, self._last.get(frame_id))
        self._last[frame_id] = ref
        counts = self.counts.get(frame_id)
        if counts is None:
            counts = self.counts[frame_id] = Counter()
        counts[verdict] += 1
        return verdict

    def reset(self, frame_id: int | None = None) -> None:
        """Forget the counter reference (all IDs, or one): the next valid frame is accepted."""
        if frame_id is None:
            self._last.clear()
        else:
            self._last.pop(frame_id, None)

    def dropped(self, verdict: Verdict) -> int:
        """Total frames dropped for ``verdict`` over all IDs."""
        return sum(c[verdict] for c in self.counts.values())
