"""The randomised suite: reproducible draws, expected sequences from the physics, cases
clear of the stroke ends, rig variants within the spread and validated, the command line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from eha_ctrl.errors import ParamError
from eha_ctrl.params import load_params
from hil.plant.params import load_rig
from hil.suite.cases import loads_suite
from hil.suite.random_suite import EVALUATION_SEEDS, TUNING_SEEDS, _excursion, _Physics, draw_suite
from hil.suite.runner import run_case
from hil.suite.spread import SPREAD, apply_variant, draw_variant

SP = load_params().supervisor


def test_seeds_of_tuning_and_evaluation_are_apart() -> None:
    assert not set(TUNING_SEEDS) & set(EVALUATION_SEEDS)


def test_a_draw_is_reproducible_and_seeds_differ() -> None:
    assert draw_suite(11, 20) == draw_suite(11, 20)
    assert draw_suite(11, 20) != draw_suite(12, 20)


@pytest.fixture(scope="module")
def spread_suite():
    return loads_suite(draw_suite(TUNING_SEEDS[0], 120, rig_spread=True), "<draw>")


def test_expected_sequences_follow_the_load_pressure(spread_suite) -> None:
    """Where the force dominates (|F| >= 15 kN) a velocity reversal's quadrants are those
    the shipped suite states by the force's sign; a force reversal switches when dF > 0."""
    n_vr = 0
    for c in spread_suite.cases:
        sp = c.spec
        if sp.kind == "velocity_reversal":
            n_vr += 1
            if abs(sp.force) >= 15e3:
                ext, ret = ("Q2", "Q3") if sp.force > 0 else ("Q1", "Q4")
                assert c.expected == ((ext, ret) if sp.v0 > 0 else (ret, ext)), c.name
        else:
            assert len(c.expected) == (2 if sp.df > 0 else 1), c.name
    assert 30 < n_vr < 90


def test_every_case_stays_clear_of_the_stroke_ends(spread_suite) -> None:
    for c in spread_suite.cases:
        lo, hi = _excursion(c.spec, c.timing)
        assert c.spec.x0 + lo >= SP.x_min + SP.x_slow - 1e-9, c.name
        assert c.spec.x0 + hi <= SP.x_max - SP.x_slow + 1e-9, c.name


def test_variants_lie_within_the_spread(spread_suite) -> None:
    base = load_rig()
    for c in spread_suite.cases:
        v = dict(c.variant)
        for row in SPREAD:
            for k in row.keys:
                section, _, name = k.partition(".")
                nominal = getattr(getattr(base, section), name)
                x = v[k] if row.absolute else (v[k] / nominal if nominal else 1.0)
                assert row.lo - 1e-9 <= x <= row.hi + 1e-9, (c.name, k, x)


def test_a_bad_variant_is_refused_naming_the_key() -> None:
    with pytest.raises(ParamError, match="pump.leakagee"):
        apply_variant(load_rig(), {"pump.leakagee": 1e-12})
    with pytest.raises(ParamError, match="oil.bulk_modulus"):
        apply_variant(load_rig(), {"oil.bulk_modulus": -1.0})
    text = draw_suite(3, 1, rig_spread=True).replace('"rig.moving_mass"', '"rig.moving_mas"')
    with pytest.raises(ParamError, match=r"case\[0\] \[case.rig\].*rig.moving_mas"):
        loads_suite(text, "<draw>")


def test_the_physics_leaves_out_what_sits_on_a_threshold() -> None:
    phys = _Physics(load_rig())
    f_edge = phys.friction(0.1) - phys.area * phys.ext[0]  # p_load on ext_enter_q2
    assert phys.quadrant(0.1, f_edge) is None
    assert phys.quadrant(0.1, f_edge + 5e3) == "Q2"
    assert phys.quadrant(0.1, f_edge - 5e3) == "Q1"


def test_a_drawn_case_on_its_variant_runs() -> None:
    rng = np.random.default_rng(0)
    variant = draw_variant(rng, load_rig())
    suite = loads_suite(draw_suite(TUNING_SEEDS[1], 1, rig_spread=True), "<draw>")
    case = suite.cases[0]
    assert case.rig().pump.leakage == dict(case.variant)["pump.leakage"]
    met, _ = run_case(case)
    assert met["rig_variant"] and met["sequence"], met
    assert set(variant) == {k for row in SPREAD for k in row.keys}


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hil", "replay", "--no-progress", *args],
                          capture_output=True, text=True, timeout=300)


def test_the_command_line_names_what_is_missing(tmp_path: Path) -> None:
    p = _replay("--suite", "random", "--out", str(tmp_path / "a"))
    assert p.returncode == 2 and "expected --seed N" in p.stderr
    p = _replay("--suite", "synthetic", "--seed", "3", "--out", str(tmp_path / "b"))
    assert p.returncode == 2 and "expected --suite random" in p.stderr
    p = _replay("--suite", "random", "--seed", "3", "--n", "2", "--rig-spread", "--bus",
                "direct", "--out", str(tmp_path / "c"))
    assert p.returncode == 2 and "without rig variants" in p.stderr


def test_replay_random_writes_the_draw_and_names_seed_and_variants(tmp_path: Path) -> None:
    out = tmp_path / "r"
    p = _replay("--suite", "random", "--seed", str(TUNING_SEEDS[2]), "--n", "2",
                "--rig-spread", "--workers", "1", "--out", str(out))
    assert p.returncode in (0, 1), p.stderr
    report = (out / "report.md").read_text()
    assert f"seed {TUNING_SEEDS[2]}" in report and "rig variant" in report
    again = loads_suite((out / "suite.toml").read_text(), "suite.toml")
    assert len(again.cases) == 2 and all(c.variant for c in again.cases)
