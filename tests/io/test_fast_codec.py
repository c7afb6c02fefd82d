"""The codec's plans (its fast paths) give cantools' bytes and values, for every message.

The oracle is cantools itself: ``Message.encode(strict=True)`` on the values that
``Codec.to_dbc`` converts to DBC units, and ``Message.decode(decode_choices=False)`` times
the SI factor. Values are drawn on the raw grid, between grid points, at and around the
DBC bounds, outside the range, and as non-numbers; data for decoding is random bytes.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import can_db
from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.codec import Codec

DB = can_db.load_database()
CODEC = Codec(DB)
MESSAGES = [m.name for m in DB.messages]
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def cantools_encode(name: str, si: dict[str, Any]) -> bytes | type[Exception]:
    """cantools' strict encoding of SI values, or the exception class it raises."""
    msg = DB.get_message_by_name(name)
    try:
        dbc = {k: CODEC.to_dbc(k, v) for k, v in si.items()}
        return bytes(msg.encode(dbc, scaling=True, padding=False, strict=True))
    except Exception as exc:  # noqa: BLE001 - any failure: the codec must raise too
        return type(exc)


def codec_encode(name: str, si: dict[str, Any]) -> bytes | type[Exception]:
    try:
        return CODEC.encode(name, si)
    except Exception as exc:  # noqa: BLE001 - compared with cantools' outcome
        return type(exc)


def si_value(sig: Any, data: st.DataObject) -> Any:
    """One SI value for ``sig``: mostly in range, sometimes at or past a bound or odd."""
    factor = CODEC.signals[sig.name].factor
    scale, offset = sig.conversion.scale, sig.conversion.offset
    raw_lo = round((sig.minimum - offset) / scale)
    raw_hi = round((sig.maximum - offset) / scale)
    kind = data.draw(st.sampled_from(["grid", "grid", "grid", "between", "bound", "near",
                                      "outside", "odd"]), label=f"{sig.name} kind")
    if kind == "grid":
        raw = data.draw(st.integers(raw_lo, raw_hi), label=sig.name)
        return (raw * scale + offset) * factor
    if kind == "between":
        return data.draw(st.floats(sig.minimum, sig.maximum), label=sig.name) * factor
    if kind == "bound":
        return data.draw(st.sampled_from([sig.minimum, sig.maximum]), label=sig.name) * factor
    if kind == "near":  # within and just past cantools' tolerance of |scale| * 1e-6
        b = data.draw(st.sampled_from([sig.minimum, sig.maximum]), label=f"{sig.name} bound")
        d = data.draw(st.sampled_from([-2e-6, -1e-6, -5e-7, 5e-7, 1e-6, 2e-6]), label="d")
        return (b + d * abs(scale)) * factor
    if kind == "outside":
        span = sig.maximum - sig.minimum
        return data.draw(st.sampled_from([sig.minimum - span, sig.maximum + span]),
                         label=sig.name) * factor
    return data.draw(st.sampled_from([math.nan, math.inf, -math.inf, True, False, None, "1",
                                      1, 0]), label=sig.name)


def test_every_message_has_a_plan() -> None:
    """Every message of the DBC is plain: all of them run on the fast paths."""
    assert sorted(CODEC._plans) == sorted(MESSAGES)


@pytest.mark.parametrize("name", MESSAGES)
@SETTINGS
@given(data=st.data())
def test_encode_equals_cantools(name: str, data: st.DataObject) -> None:
    msg = DB.get_message_by_name(name)
    si = {s.name: si_value(s, data) for s in msg.signals}
    want, got = cantools_encode(name, si), codec_encode(name, si)
    if isinstance(want, bytes):
        assert got == want
    else:  # cantools refuses: so does the codec (its own error, or what cantools raised)
        assert got in (ProtocolError, want), (got, want)


@pytest.mark.parametrize("name", MESSAGES)
@SETTINGS
@given(data=st.data())
def test_encode_on_the_grid_takes_the_plan(name: str, data: st.DataObject) -> None:
    """In-range numbers are encoded by the plan itself (not by the fall-back), bit-identical."""
    msg = DB.get_message_by_name(name)
    si = {}
    for s in msg.signals:
        raw = data.draw(st.integers(round((s.minimum - s.offset) / s.scale),
                                    round((s.maximum - s.offset) / s.scale)), label=s.name)
        si[s.name] = (raw * s.scale + s.offset) * CODEC.signals[s.name].factor
    fast = CODEC._encode_plan(CODEC._plans[name], si)
    assert fast is not None
    assert fast == cantools_encode(name, si)


@pytest.mark.parametrize("name", MESSAGES)
@SETTINGS
@given(data=st.data())
def test_decode_equals_cantools(name: str, data: st.DataObject) -> None:
    msg = DB.get_message_by_name(name)
    payload = data.draw(st.binary(min_size=msg.length, max_size=msg.length), label="data")
    raw = msg.decode(payload, decode_choices=False, scaling=True)
    assert isinstance(raw, dict)
    want = {}
    for k, v in raw.items():
        f = CODEC.signals[k].factor
        want[k] = v * f if f != 1.0 else v
    got_name, got = CODEC.decode(msg.frame_id, bytearray(payload))
    assert got_name == name
    assert list(got) == list(want)  # same signals in the same order
    for k in want:  # same values of the same type, bit for bit
        assert type(got[k]) is type(want[k]), k
        assert repr(got[k]) == repr(want[k]), k


@pytest.mark.parametrize("name", MESSAGES)
def test_decode_errors_as_before(name: str) -> None:
    msg = DB.get_message_by_name(name)
    for n in (0, msg.length - 1, msg.length + 1):
        with pytest.raises(ProtocolError, match=f"0x{msg.frame_id:03X}.*expected {msg.length}"):
            CODEC.decode(msg.frame_id, bytes(n))


@pytest.mark.parametrize("name", MESSAGES)
@SETTINGS
@given(data=st.data())
def test_receive_ranges_equal_in_range(name: str, data: st.DataObject) -> None:
    """The receive path's per-message limits decide as ``Codec.in_range`` does."""
    msg = DB.get_message_by_name(name)
    ranges = CODEC.ranges(msg.frame_id)
    assert ranges is not None and [r[0] for r in ranges] == [s.name for s in msg.signals]
    for k, lo, hi in ranges:
        info = CODEC.signals[k]
        span = info.maximum - info.minimum
        v = data.draw(st.floats(info.minimum - 0.1 * span, info.maximum + 0.1 * span)
                      | st.sampled_from([lo, hi, info.minimum, info.maximum]), label=k)
        assert (lo <= v <= hi) == CODEC.in_range(k, v), k
