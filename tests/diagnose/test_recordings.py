"""Loaders: round trips, and bad files raising RecordingError that names file and line/field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from eha_ctrl.errors import RecordingError
from recordings import Recording, from_can_log, from_csv, from_emps_mat, from_mf4, load
from recordings.csvfile import to_csv_text

EMPS = Path("/work/shared/data/emps/DATA_EMPS.mat")


def _rec() -> Recording:
    t = np.arange(50) * 1e-3
    return Recording.from_arrays(
        {"t": t, "x": np.sin(t), "p_pist": 3e5 + t}, {"t": "s", "x": "m", "p_pist": "Pa"},
        source="<test>", constants={"kp": 2.0}, constant_units={"kp": "1/s"},
    )


def test_csv_round_trip(tmp_path: Path) -> None:
    rec = _rec()
    f = tmp_path / "r.csv"
    f.write_text(to_csv_text(rec))
    back = load(f)
    assert back.names == ("x", "p_pist")
    assert back.unit("p_pist") == "Pa"
    assert back.constants["kp"] == 2.0
    np.testing.assert_array_equal(back["x"], rec["x"])


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("t [s],x [m]\n0,1\n0.001,2\n0.002\n", "line 4: expected 2 fields, but got 1"),
        ("t [s],x [m]\n0,1\n0.001,abc\n", "line 3: expected a number, but got 'abc'"),
        ("t [s],x\n0,1\n", "column 2: expected 'name [unit]'"),
        ("t [ms],x [m]\n0,1\n1,2\n", "expected the first column in [s]"),
        ("t [s],x [m]\n0,1\n0.002,2\n0.001,3\n", "line 4: expected time after"),
        ("# only a comment\n", "expected a header, but got end of file"),
        ("t [s],x [m]\n0,1\n0.001,nan\n", "line 3: expected finite numbers"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path: Path, text: str, fragment: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(RecordingError) as exc:
        from_csv(f)
    assert str(f) in str(exc.value)
    assert fragment in str(exc.value)


def test_mat_missing_field_and_truncated(tmp_path: Path) -> None:
    f = tmp_path / "e.mat"
    scipy.io.savemat(f, {"t": np.arange(5.0), "qm": np.zeros(5), "qg": np.zeros(5)})
    with pytest.raises(RecordingError, match=r"expected field 'vir'"):
        from_emps_mat(f)
    scipy.io.savemat(f, {"t": np.arange(5.0), "qm": np.zeros(5), "qg": np.zeros(5),
                         "vir": np.zeros(4)})
    with pytest.raises(RecordingError, match=r"field 'vir': expected 5 samples"):
        from_emps_mat(f)
    good = f.read_bytes()
    f.write_bytes(good[: len(good) // 2])
    with pytest.raises(RecordingError, match=str(f)):
        from_emps_mat(f)
    with pytest.raises(RecordingError, match="does not exist"):
        from_emps_mat(tmp_path / "nope.mat")


def test_real_emps_file_loads() -> None:
    if not EMPS.is_file():
        pytest.skip(f"EMPS data not found at {EMPS}")
    rec = from_emps_mat(EMPS)
    assert rec.n == 24841 and rec.dt == pytest.approx(1e-3)
    assert rec.unit("vir") == "V"
    assert rec.constants["kp"] == pytest.approx(160.18)


def test_mf4_round_trip(tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    t = np.arange(100) * 1e-3
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.cos(t), t, name="x", unit="m"),
                Signal(2 * t, t, name="p", unit="Pa")])
    f = tmp_path / "r.mf4"
    mdf.save(f, overwrite=True)
    rec = from_mf4(f)
    assert set(rec.names) == {"x", "p"}
    assert rec.unit("p") == "Pa"
    np.testing.assert_allclose(rec["x"], np.cos(t))
    f.write_bytes(f.read_bytes()[:200])
    with pytest.raises(RecordingError, match=str(f)):
        from_mf4(f)


def test_can_log_decodes_with_any_dbc(tmp_path: Path) -> None:
    import can
    import cantools

    db = cantools.database.load_string(
        'VERSION ""\nBU_: A\nBO_ 256 Pos: 4 A\n SG_ x : 0|16@1- (0.001,0) [-30|30] "m" A\n'
        ' SG_ f : 16|16@1+ (1,0) [0|65535] "N" A\n',
        database_format="dbc",
    )
    f = tmp_path / "log.asc"
    with can.Logger(str(f)) as logger:
        for k in range(20):
            data = db.encode_message("Pos", {"x": 0.01 * k, "f": k}, strict=True)
            logger(can.Message(timestamp=100.0 + 0.01 * k, arbitration_id=256, data=data,
                               is_extended_id=False))
            logger(can.Message(timestamp=100.0 + 0.01 * k + 0.001, arbitration_id=0x7FF,
                               data=b"\x00", is_extended_id=False))
    rec = from_can_log(f, db)
    assert rec.unit("Pos.x") == "m"
    np.testing.assert_allclose(rec["Pos.x"], 0.01 * np.arange(20), atol=1e-9)
    assert rec.t[0] == 0.0


def test_unknown_suffix() -> None:
    with pytest.raises(RecordingError, match="expected a suffix"):
        load("x.parquet")
