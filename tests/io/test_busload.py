"""Bus load: formulas against hand-checkable cases, and the default set-up below 50 %."""

from __future__ import annotations

import pytest

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.busload import LOAD_LIMIT, bus_load, bus_rates, frame_bits, main


def test_classic_worst_case_frame_lengths():
    # Standard-ID classic frames with worst-case stuffing and 3-bit interframe space
    assert frame_bits(8, fd=False) == (135, 0)  # -> ~7,400 frames/s at 1 Mbit/s
    assert frame_bits(0, fd=False) == (55, 0)
    assert frame_bits(8, fd=False, extended=True) == (160, 0)


def test_fd_phase_split():
    nom, dat = frame_bits(8, fd=True)
    # nominal: 17 arbitration bits + 4 stuff + 13 (CRC delim, ACK, EOF, IFS)
    assert nom == 34
    # data: ESI+DLC+64 data + 17 dynamic stuff + 4 stuff count + CRC17 + 6 fixed stuff
    assert dat == 5 + 64 + 17 + 4 + 17 + 6
    # above 16 bytes the CRC is 21 bits with 7 fixed stuff bits
    nom20, dat20 = frame_bits(20, fd=True)
    assert dat20 == 5 + 160 + (_s(17 + 5 + 160) - 4) + 4 + 21 + 7
    # without bit-rate switching everything is at the nominal rate
    assert frame_bits(8, fd=True, brs=False) == (nom + dat, 0)
    with pytest.raises(ProtocolError):
        frame_bits(9, fd=True)


def _s(k):
    return (k - 1) // 4


def test_default_setup_below_half_the_bus(db):
    load = bus_load(db)
    assert bus_rates(db) == (1_000_000.0, 5_000_000.0)
    assert load.total <= LOAD_LIMIT
    assert load.total == pytest.approx(load.nominal_load + load.data_load)
    assert load.frames_per_second == pytest.approx(sum(1000.0 / m.cycle_time for m in db.messages))


def test_slower_rates_would_not_fit(db):
    assert bus_load(db, 500_000, 2_000_000).total > LOAD_LIMIT


def test_cli_prints_table_and_passes(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "total" in out and "OK" in out
