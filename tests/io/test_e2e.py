"""End-to-end protection: CRC definition, accept/reject table, counters per reason."""

from __future__ import annotations

import random

import pytest
from eha_io_oracles import crc8_sae_j1850

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.e2e import E2EReceiver, Verdict, crc8

VALVE = {"ValveCmd_DiffPist": 1, "ValveCmd_DiffRod": 0, "ValveCmd_LhPist": 0.75,
         "ValveCmd_LhRod": 0.0}


def test_crc_matches_crccheck_sae_j1850():
    from crccheck.crc import Crc8SaeJ1850

    rng = random.Random(1)
    for n in range(0, 70):
        data = bytes(rng.randrange(256) for _ in range(n + 2))
        did = data[0] | data[1] << 8
        assert crc8(did, data[2:]) == Crc8SaeJ1850.calc(data) == crc8_sae_j1850(data)


def test_crc_is_sae_j1850():
    assert crc8_sae_j1850(b"123456789") == 0x4B  # catalogue check value
    assert crc8(0x0000, b"") == crc8_sae_j1850(b"\x00\x00")
    payload = bytes(range(1, 12))
    assert crc8(0x1234, payload) == crc8_sae_j1850(b"\x34\x12" + payload)


def frames(e2e, counters):
    return [e2e.protect("CTRL_ValveCmd", VALVE, c) for c in counters]


@pytest.mark.parametrize(
    "counters, verdicts",
    [
        ([0, 1, 2, 3], ["ok", "ok", "ok", "ok"]),
        ([14, 15, 0, 1], ["ok", "ok", "ok", "ok"]),  # wrap
        ([5, 5], ["ok", "repeat"]),
        ([5, 7, 8], ["ok", "jump", "ok"]),  # resync after a jump
        ([5, 4], ["ok", "jump"]),  # going back is a jump of 15
        ([3, 3, 3, 4], ["ok", "repeat", "repeat", "ok"]),
    ],
)
def test_counter_table(e2e, counters, verdicts):
    rx = E2EReceiver(e2e)
    got = [rx.accept(0x110, f).value for f in frames(e2e, counters)]
    assert got == verdicts
    for v in set(verdicts):
        assert rx.dropped(Verdict(v)) == verdicts.count(v)


def test_crc_failures_are_dropped_and_counted(e2e):
    rx = E2EReceiver(e2e)
    good = frames(e2e, [0, 1])
    bad = bytearray(good[1])
    bad[3] ^= 0x01  # one bit of the LH_pist current
    assert rx.accept(0x110, good[0]) is Verdict.OK
    assert rx.accept(0x110, bytes(bad)) is Verdict.CRC
    assert rx.accept(0x110, good[1]) is Verdict.OK  # reference unchanged by the bad frame
    assert rx.counts[0x110][Verdict.CRC] == 1


def test_data_id_protects_against_masquerade(e2e):
    # the same bytes under another protected ID of equal length fail the CRC
    data = frames(e2e, [1])[0]
    assert E2EReceiver(e2e).accept(0x100, data) is Verdict.CRC


def test_length_and_unprotected(e2e):
    rx = E2EReceiver(e2e)
    assert rx.accept(0x110, bytes(7)) is Verdict.LENGTH
    assert rx.accept(0x080, bytes(4)) is Verdict.UNPROTECTED


def test_protect_refuses_crc_and_counter_from_the_caller(e2e):
    with pytest.raises(ProtocolError, match="ValveCmd_Counter"):
        e2e.protect("CTRL_ValveCmd", {**VALVE, "ValveCmd_Counter": 3}, 3)
    with pytest.raises(ProtocolError, match="E2E-protected"):
        e2e.protect("HOST_Sync", {"Sync_Counter": 1}, 0)


def test_seal_matches_protect(e2e):
    a = e2e.protect("CTRL_ValveCmd", VALVE, 2)
    assert e2e.seal(0x110, a, 9) == e2e.protect("CTRL_ValveCmd", VALVE, 9)


def test_reset_accepts_any_counter_again(e2e):
    rx = E2EReceiver(e2e)
    f = frames(e2e, [4, 4])
    assert rx.accept(0x110, f[0]) is Verdict.OK
    rx.reset(0x110)
    assert rx.accept(0x110, f[1]) is Verdict.OK
