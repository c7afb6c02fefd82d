"""The valve mapping file: the shipped example loads; every inconsistency names its entry."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from eha_ctrl.drives.mapped import example_mapping
from eha_ctrl.drives.mapping import load_mapping
from eha_ctrl.errors import ParamError

EXAMPLE = example_mapping()


def test_example_mapping_loads() -> None:
    m = load_mapping(EXAMPLE)
    assert m.completes_period == "VD_Status"
    assert m.command["i_lh_pist"].factor == 1e-3
    assert m.feedback["diff_rod"].signal == "VD_Out4Feedback"
    assert len(m.faults) == 4
    assert all(i > 0x7FF for i in m.frame_ids())  # 29-bit J1939-style IDs


def variant(tmp_path: Path, old: str, new: str, dbc: tuple[str, str] | None = None) -> Path:
    text = EXAMPLE.read_text()
    assert old in text, old
    (tmp_path / "m.toml").write_text(text.replace(old, new, 1))
    dbc_text = (EXAMPLE.parent / "valve_j1939.dbc").read_text()
    if dbc is not None:
        assert dbc[0] in dbc_text, dbc[0]
        dbc_text = dbc_text.replace(*dbc)
    (tmp_path / "valve_j1939.dbc").write_text(dbc_text)
    return tmp_path / "m.toml"




@pytest.mark.parametrize("old, new, dbc, pattern", [
    ('[messages.VD_Diag]', '[messages.VD_Diagnose]', None,
     r"\[messages.VD_Diagnose\]: expected a message of valve_j1939.dbc, but got 'VD_Diagnose'"),
    ('signal = "VD_Out1CurrentCmd"', 'signal = "VD_Out1Cmd"', None,
     r"\[command.i_lh_pist\]: expected a signal of message VD_Command, but got 'VD_Out1Cmd'"),
    ('signal = "VD_Out2Current", unit = "mA"', 'signal = "VD_Out2Current", unit = "A"', None,
     r"\[feedback.i_lh_rod.unit\]: expected the unit of VD_Status.VD_Out2Current in the DBC "
     r"\('mA'\), but got 'A'"),
    ('diff_rod = { message = "VD_Command", signal = "VD_Out4State", on = 1, off = 0 }\n', '',
     None, r"\[command\]: expected logical signal\(s\) \['diff_rod'\], but got none"),
    ('[[command.fixed]]\nmessage = "VD_Command"\nsignal = "VD_Enable"\nvalue = 1\n', '', None,
     r"\[messages.VD_Command\]: expected every signal mapped, counter or fixed, but got "
     r"unmapped \['VD_Enable'\]"),
    ('cycle_time = 0.01', 'cycle_time = 0.0125', None,
     r"\[messages.VD_Diag.cycle_time\]: expected a multiple of the period"),
    ('diff_pist = { message = "VD_Status"', 'diff_pist = { message = "VD_Command"', None,
     r"\[feedback.diff_pist\]: expected a feedback message, but got 'VD_Command'"),
    ('signal = "VD_Out3State", on = 1, off = 0', 'signal = "VD_Out3State", on = 4, off = 0',
     None, r"\[command.diff_pist.on\]: expected a raw value 0..3"),
    ('unit = "mA" }', 'unit = "mA", scale = 2 }', None,
     r"\[command.i_lh_pist\]: expected keys \['message', 'signal', 'unit'\], but got unknown "
     r"\['scale'\]"),
])
def test_bad_mapping_names_the_entry(tmp_path: Path, old: str, new: str,
                                     dbc: tuple[str, str] | None, pattern: str) -> None:
    path = variant(tmp_path, old, new, dbc)
    with pytest.raises(ParamError, match=pattern):
        load_mapping(path)


def test_range_that_cannot_carry_the_peak_current_is_rejected(tmp_path: Path) -> None:
    path = variant(tmp_path, "dbc = ", "dbc = ", (
        'VD_Out1CurrentCmd : 0|16@1+ (1,0) [0|2000]', 'VD_Out1CurrentCmd : 0|16@1+ (1,0) [0|1000]'))
    with pytest.raises(ParamError, match=r"\[command.i_lh_pist\]: expected a range that carries "
                                         r"0..1.5 A, but got 0..1 A"):
        load_mapping(path)


def test_coarse_current_resolution_is_rejected(tmp_path: Path) -> None:
    path = variant(tmp_path, "dbc = ", "dbc = ", (
        'VD_Out2CurrentCmd : 16|16@1+ (1,0) [0|2000]',
        'VD_Out2CurrentCmd : 16|16@1+ (20,0) [0|2000]'))
    with pytest.raises(ParamError, match=r"\[command.i_lh_rod\]: expected a resolution of at "
                                         r"most 0.01 A, but got 0.02 A"):
        load_mapping(path)


def test_missing_dbc_is_named(tmp_path: Path) -> None:
    shutil.copy(EXAMPLE, tmp_path / "m.toml")
    with pytest.raises(ParamError, match=r"\[dbc\]: expected a readable DBC"):
        load_mapping(tmp_path / "m.toml")


def test_daemon_check_rejects_a_bad_mapping_before_the_bus(tmp_path: Path, capsys) -> None:
    from eha_ctrl.cli import main

    path = variant(tmp_path, 'signal = "VD_Out1CurrentCmd"', 'signal = "VD_Out1Cmd"')
    rc = main(["check", "--valves", "mapped", "--valve-mapping", str(path)])
    assert rc == 2
    assert "command.i_lh_pist" in capsys.readouterr().err


def test_feedback_with_a_repeated_counter_is_dropped() -> None:
    import numpy as np

    from eha_ctrl.drives.mapped import MappedValves
    from eha_ctrl.io.codec import Codec
    from firmware_model import slots as L
    from firmware_model.mapped_valve import MappedValveDriver

    class _IO:
        codec = Codec()

    m = load_mapping(EXAMPLE)
    drv, be = MappedValveDriver(m), MappedValves(_IO(), m)
    meas = np.zeros(L.NM)
    meas[L.M_I_LHP] = 0.8
    first = [f for f in drv.frames(meas) if f.arbitration_id == 0x0CFF2080][0]
    second = [f for f in drv.frames(meas) if f.arbitration_id == 0x0CFF2080][0]
    assert be.feed(first, 0.001) == "VALVE_Status"
    assert be.feed(first, 0.002) is True  # same counter again: dropped, not a new period
    assert be.drops["repeat"] == 1
    assert be.feed(second, 0.002) == "VALVE_Status"
    assert be.feedback(0.002).i_lh_pist == pytest.approx(0.8)
