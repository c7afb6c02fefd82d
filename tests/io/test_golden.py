"""Golden bytes for every DBC frame, derived independently of cantools' packer.

Signal values come from each signal's own range; the expected raw integers from the DBC's
scale/offset; the expected bytes from a separate little-endian packer and a bitwise CRC.
Nothing of the frame table is written down here.
"""

from __future__ import annotations

import pytest
from eha_io_oracles import crc8_sae_j1850, pack_le

import can_db
from eha_ctrl.io.codec import si_unit

MESSAGES = [m.name for m in can_db.load_database().messages]


def sample_values(msg, k: int) -> dict[str, tuple[float, int]]:
    """Per signal: (physical DBC value, raw integer), spread over the range, varying with k."""
    out = {}
    for i, s in enumerate(msg.signals):
        frac = ((i * 7 + k * 3) % 11) / 10.0  # 0.0 .. 1.0, both ends included
        v = s.minimum + frac * (s.maximum - s.minimum)
        raw = round((v - s.offset) / s.scale)
        out[s.name] = (raw * s.scale + s.offset, raw)
    return out


@pytest.mark.parametrize("name", MESSAGES)
@pytest.mark.parametrize("k", range(4))
def test_golden_bytes(codec, e2e, db, name, k):
    msg = db.get_message_by_name(name)
    values = sample_values(msg, k)
    protected = e2e.layout(name) if e2e.is_protected(msg.frame_id) else None
    fields = []
    si = {}
    for s in msg.signals:
        phys, raw = values[s.name]
        if protected and s.name == protected.counter_signal:
            raw = k % 16
        if protected and s.name == protected.crc_signal:
            raw = 0
        fields.append((s.start, s.length, raw & ((1 << s.length) - 1)))
        si[s.name] = phys * si_unit(s.unit)[1]
    expected = bytearray(pack_le(msg.length, fields))
    if protected:
        data_id = int(msg.dbc.attributes["EhaE2EDataId"].value)
        expected[0] = crc8_sae_j1850(bytes((data_id & 0xFF, data_id >> 8)) + bytes(expected[1:]))
        for key in (protected.crc_signal, protected.counter_signal):
            del si[key]
        got = e2e.protect(name, si, counter=k)
    else:
        got = codec.encode(name, si)
    assert got.hex() == bytes(expected).hex()

    # and back: the decoded SI values are the quantised ones
    dname, decoded = codec.decode(msg.frame_id, got)
    assert dname == name
    for key, value in si.items():
        assert decoded[key] == pytest.approx(value, rel=1e-12, abs=1e-9), key
