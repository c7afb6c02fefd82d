"""The DBC itself: loads in cantools and canmatrix alike, and every message is complete."""

from __future__ import annotations

import canmatrix.formats
import pytest

import can_db
from eha_ctrl.errors import EhaError, ProtocolError


def test_cantools_and_canmatrix_agree(db):
    cm = canmatrix.formats.loadp_flat(can_db.dbc_path(), import_type="dbc")
    ct = {m.frame_id: m for m in db.messages}
    cx = {f.arbitration_id.id: f for f in cm.frames}
    assert set(ct) == set(cx)
    for fid, m in ct.items():
        f = cx[fid]
        assert f.name == m.name
        assert f.size == m.length
        assert f.is_fd == m.is_fd
        assert int(f.cycle_time) == m.cycle_time
        ct_sigs = {s.name: s for s in m.signals}
        cx_sigs = {s.name: s for s in f.signals}
        assert set(ct_sigs) == set(cx_sigs), m.name
        for name, s in ct_sigs.items():
            x = cx_sigs[name]
            assert (x.start_bit, x.size, x.is_signed) == (s.start, s.length, s.is_signed), name
            assert float(x.factor) == pytest.approx(s.scale), name
            assert float(x.offset) == pytest.approx(s.offset), name
            assert float(x.min) == pytest.approx(s.minimum), name
            assert float(x.max) == pytest.approx(s.maximum), name
            assert (x.unit or "") == (s.unit or ""), name


def test_every_message_is_fd_cyclic_and_fully_specified(db):
    for m in db.messages:
        assert m.is_fd, m.name
        assert m.cycle_time and m.cycle_time > 0, m.name
        assert not m.is_extended_frame, m.name
        for s in m.signals:
            assert s.unit, f"{m.name}.{s.name}: unit"
            assert s.minimum is not None and s.maximum is not None, f"{m.name}.{s.name}"
            assert s.minimum < s.maximum, s.name
            assert s.byte_order == "little_endian", s.name  # the golden packer below assumes it
            raw_lo = -(1 << (s.length - 1)) if s.is_signed else 0
            raw_hi = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
            assert raw_lo * s.scale + s.offset <= s.minimum + 1e-9, s.name
            assert raw_hi * s.scale + s.offset >= s.maximum - 1e-9, s.name


def test_resolutions_meet_the_requirements(db):
    # Requirements per unit: pressure <= 0.01 bar, position <= 0.01 mm, force <= 1 N,
    # valve current <= 1 mA.
    limits = {"bar": 0.01, "mm": 0.01, "N": 1.0, "A": 0.001}
    for m in db.messages:
        for s in m.signals:
            if s.unit in limits and not (s.unit == "A" and m.name == "INV_Status"):
                assert s.scale <= limits[s.unit] + 1e-12, s.name


def test_e2e_data_ids_unique_and_on_every_message_but_sync(db):
    ids = {}
    for m in db.messages:
        attr = m.dbc.attributes.get("EhaE2EDataId")
        value = int(attr.value) if attr is not None else 0
        if m.name == "HOST_Sync":
            assert value == 0
            continue
        assert value, m.name
        ids[m.name] = value
    assert len(set(ids.values())) == len(ids)


def test_classic_variant_is_refused_with_the_reason():
    with pytest.raises(can_db.DbcError, match="fd=True"):
        can_db.load_database(fd=False)


def test_protocol_errors_are_dbc_errors_and_project_errors():
    assert issubclass(ProtocolError, can_db.DbcError)
    assert issubclass(ProtocolError, EhaError)
    assert issubclass(can_db.DbcError, ValueError)
