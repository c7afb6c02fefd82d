"""Properties over every frame: in-range values round-trip to their quantised value, and every
single-bit error of a protected frame is caught by the CRC."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import can_db
from eha_ctrl.io.codec import si_unit
from eha_ctrl.io.e2e import E2EReceiver, Verdict

DB = can_db.load_database()
MESSAGES = [m.name for m in DB.messages]


@pytest.mark.parametrize("name", MESSAGES)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_in_range_values_round_trip(codec, name, data):
    msg = DB.get_message_by_name(name)
    si = {}
    for s in msg.signals:
        raw_lo = round((s.minimum - s.offset) / s.scale)
        raw_hi = round((s.maximum - s.offset) / s.scale)
        raw = data.draw(st.integers(raw_lo, raw_hi), label=s.name)
        si[s.name] = (raw * s.scale + s.offset) * si_unit(s.unit)[1]
    _, out = codec.decode(msg.frame_id, codec.encode(name, si))
    for k, v in si.items():
        assert out[k] == pytest.approx(v, rel=1e-12, abs=1e-9), k


@pytest.mark.parametrize("name", [n for n in MESSAGES if n != "HOST_Sync"])
def test_every_single_bit_error_fails_the_crc(e2e, name):
    msg = DB.get_message_by_name(name)
    lay = e2e.layout(name)
    values = {}
    for s in msg.signals:
        if s.name in (lay.crc_signal, lay.counter_signal):
            continue
        values[s.name] = 0.5 * (s.minimum + s.maximum) * si_unit(s.unit)[1]
    good = e2e.protect(name, values, counter=1)
    for bit in range(8 * len(good)):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        verdict, _ = e2e.check(msg.frame_id, bytes(bad), last_counter=0)
        assert verdict is Verdict.CRC, (name, bit)
    assert E2EReceiver(e2e).accept(msg.frame_id, good) is Verdict.OK
