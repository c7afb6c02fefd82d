"""Suite data: the shipped file is the generator's output, validated, with sane profiles."""

from __future__ import annotations

from pathlib import Path

import pytest

from eha_ctrl.errors import ParamError
from hil.suite.cases import SYNTHETIC, generate, load_suite


def test_shipped_file_matches_the_generator() -> None:
    assert SYNTHETIC.read_text() == generate()


def test_matrix_is_complete() -> None:
    s = load_suite()
    vr = [c for c in s.cases if c.spec.kind == "velocity_reversal"]
    fr = [c for c in s.cases if c.spec.kind == "force_reversal"]
    assert len(vr) == 7 * 6 and len(fr) == 4 * 3 * 4
    assert {c.spec.force for c in vr} == {f * 1e3 for f in (-45, -30, -15, 0, 15, 30, 45)}
    assert {round(c.spec.v0, 3) for c in vr} == {0.05, 0.1, 0.15, -0.05, -0.1, -0.15}
    assert {c.spec.group for c in fr} == {"fr_Q1-Q2", "fr_Q2-Q1", "fr_Q3-Q4", "fr_Q4-Q3"}
    assert {c.spec.df for c in fr} == {0.0, 2e3, 5e3, 10e3}


@pytest.mark.parametrize(("name", "seq", "rest"), [
    ("vr_F-30kN_v+100", ("Q1", "Q4"), True),
    ("vr_F0kN_v+100", ("Q1", "Q3"), False),
    ("vr_F+30kN_v+100", ("Q2", "Q3"), False),
    ("vr_F-30kN_v-100", ("Q4", "Q1"), False),
    ("vr_F0kN_v-100", ("Q3", "Q1"), True),
    ("vr_F+30kN_v-100", ("Q3", "Q2"), True),
    ("fr_Q1-Q2_v+50_dF2", ("Q1", "Q2"), False),
    ("fr_Q4-Q3_v-50_dF0", ("Q4",), False),
])
def test_expected_sequences(name: str, seq: tuple, rest: bool) -> None:
    c = load_suite().case(name)
    assert c.expected == seq and c.spec.rest == rest


def test_velocity_reversal_profile() -> None:
    c = load_suite().case("vr_F-30kN_v+100")
    t0, t1 = c.window
    assert c.velocity(0.0) == 0.0
    assert c.velocity(t0 - 0.01) == pytest.approx(0.1)
    assert c.velocity(0.5 * (t0 + t1)) == pytest.approx(0.0, abs=1e-12)
    assert c.velocity(t1 + 0.01) == pytest.approx(-0.1)
    assert c.velocity(c.duration) == 0.0
    assert c.force(1.0) == -30e3


def test_force_reversal_profile_centres_the_band() -> None:
    c = load_suite().case("fr_Q1-Q2_v+100_dF5")
    t0, t1 = c.window
    assert c.force(t0) == pytest.approx(c.spec.f_mean - 5e3)
    assert c.force(t1) == pytest.approx(c.spec.f_mean + 5e3)
    # middle of the band: p_load = (F_fric - F)/A_pist = -8 bar at 0.1 m/s
    a_p = 3.1172e-3
    assert (300 + 200 - c.spec.f_mean) / a_p == pytest.approx(-8e5, rel=1e-3)
    z = load_suite().case("fr_Q1-Q2_v+100_dF0")
    assert z.force(0.0) == pytest.approx(z.spec.f_mean - 2e3)
    assert z.force(z.window[0]) == pytest.approx(z.spec.f_mean)


def test_bad_suite_files_name_the_key(tmp_path: Path) -> None:
    text = SYNTHETIC.read_text()
    f = tmp_path / "s.toml"
    f.write_text(text.replace('expected = ["Q1", "Q4"]', 'expected = ["Q1", "Q5"]', 1))
    with pytest.raises(ParamError, match="expected quadrants Q1..Q4, but got 'Q5'"):
        load_suite(f)
    f.write_text(text.replace("tolerance = 0.005", "tolerance = 5.0"))
    with pytest.raises(ParamError, match=r"key 'tolerance' \[m/s\]"):
        load_suite(f)
    f.write_text(text.replace('kind = "force_reversal"', 'kind = "ramp"', 1))
    with pytest.raises(ParamError, match="but got 'ramp'"):
        load_suite(f)
