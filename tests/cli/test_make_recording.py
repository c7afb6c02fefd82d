"""make-recording: the truth rig with effects, in closed loop, written as CSV or a CAN log."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eha_ctrl.errors import ParamError
from hil.rigmodel.make_recording import make_recording, parse_effect
from recordings.drives import load_can_recording
from recordings.load import load

CASE = "vr_F-30kN_v+100"


def test_parse_effect() -> None:
    assert parse_effect("coulomb_friction:Fc=150") == ("coulomb_friction", {"Fc": 150.0})
    assert parse_effect("pipe_loss:c1=1e10,c2=2e12") == ("pipe_loss", {"c1": 1e10, "c2": 2e12})
    for bad in ("coulomb_friction", "x:Fc", "x:Fc=abc", ":Fc=1"):
        with pytest.raises(ParamError, match="--effect"):
            parse_effect(bad)


def test_csv_and_can_log_hold_the_same_channels(tmp_path: Path) -> None:
    make_recording(CASE, {}, 3, tmp_path / "r.csv")
    make_recording(CASE, {}, 3, tmp_path / "r.blf")
    a, b = load(tmp_path / "r.csv"), load_can_recording(tmp_path / "r.blf")
    assert a.n == b.n > 1000
    for name in ("p_pist", "p_rod", "x", "speed", "f_lc", "diff_rod"):
        # the CAN log carries the DBC resolution (0.1 mA currents, 0.25 rpm)
        assert np.allclose(a[name], b[name], rtol=0, atol=1e-3 * (np.ptp(a[name]) + 1))


def test_an_effect_changes_the_recording(tmp_path: Path) -> None:
    make_recording(CASE, {}, 3, tmp_path / "clean.csv")
    make_recording(CASE, {"force_offset": {"F0": 3000.0}}, 3, tmp_path / "eff.csv")
    clean, eff = load(tmp_path / "clean.csv"), load(tmp_path / "eff.csv")
    # at standstill before the move, the trapped piston chamber carries 3 kN more
    k = slice(50, 250)
    dp = (eff["p_pist"][k] - clean["p_pist"][k]).mean()
    assert dp * 3.117e-3 == pytest.approx(3000.0, rel=0.1)


def test_bad_arguments_exit_2_and_write_nothing(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    for args in (["--case", "nope"], ["--case", CASE, "--effect", "bogus:a=1"],
                 ["--case", CASE, "--effect", "coulomb_friction:nope=1"]):
        r = subprocess.run([sys.executable, "-m", "hil", "make-recording", *args, "--out",
                            str(out)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert not out.exists()
