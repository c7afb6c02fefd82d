"""Load-cycle files, the loader's errors and the scaling procedure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from eha_ctrl.errors import RecordingError
from eha_ctrl.paramfile import replace
from hil.cycles import BUILTIN, LoadCycle, load_builtin, load_cycle
from hil.cycles.loader import parse_cycle
from hil.cycles.scaling import (
    REFERENCE_SCALING,
    linear_scaled,
    max_velocity,
    pressure_limit,
    scale_cycle,
    to_rig,
)
from hil.cycles.synth import CYCLES, _csv
from hil.plant.params import load_rig

RIG = load_rig()


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_shipped_files_are_what_the_synthesis_writes(name: str) -> None:
    from hil.cycles.loader import builtin_path

    assert builtin_path(name).read_text(encoding="utf-8") == _csv(CYCLES[name], name)


def test_1p8t_arm_cycle_matches_the_paper_figures() -> None:
    sc = to_rig(load_builtin("1.8t_dig_dump_arm"), RIG, REFERENCE_SCALING)
    assert sc.duration == pytest.approx(55.0, abs=0.01)
    assert 3.5e3 <= sc.peak_power() <= 4.5e3  # paper 002: ~4 kW peak on the arm
    assert sc.force.max() > 0 > sc.force.min()  # both load directions (Q1 -> Q2 switches)


def test_units_are_converted_to_si(tmp_path: Path) -> None:
    p = tmp_path / "c.csv"
    p.write_text("# comment\nt [ms], x [mm], p_load [bar]\n0, 100, 50\n10, 101, 60\n")
    c = load_cycle(p)
    np.testing.assert_allclose(c.t, [0.0, 0.01])
    np.testing.assert_allclose(c.x, [0.1, 0.101])
    np.testing.assert_allclose(c.load, [50e5, 60e5])
    assert c.load_kind == "p_load"
    np.testing.assert_allclose(c.force_on(RIG), -c.load * RIG.cylinder.area_piston)
    c2 = parse_cycle(["t [s],x [m],F [kN]", "0,0.1,-2", "1,0.2,-3"], "mem", "m")
    np.testing.assert_allclose(c2.load, [-2e3, -3e3])


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("t [s], x [m]\n0,1\n", "line 1: expected 3 header columns"),
        ("t [s], x [in], F [N]\n0,1,2\n1,1,2\n", "line 1: column 2 (x): expected a unit"),
        ("t [s], y [m], F [N]\n", "line 1: column 2: expected x, but got 'y'"),
        ("t [s], x [m], F [N]\n0,1,2\n1,a,2\n", "line 3: column 2 (x): expected a number"),
        ("t [s], x [m], F [N]\n0,1,2\n0,1,2\n", "line 3: column 1 (t): expected a time after"),
        ("t [s], x [m], F [N]\n0,1,2\n1,1\n", "line 3: expected 3 fields"),
        ("t [s], x [m], F [N]\n0,1,nan\n", "line 2: column 3 (F): expected a finite number"),
        ("t [s], x [m], F [N]\n0,1,2\n", "expected at least 2 data lines"),
        ("# only\n", "expected a header"),
    ],
)
def test_loader_errors_name_file_line_and_column(tmp_path: Path, text: str, where: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(RecordingError) as ei:
        load_cycle(p)
    msg = str(ei.value)
    assert str(p) in msg and where in msg


def test_max_velocity_is_derived_from_the_parameters() -> None:
    v_ext, v_ret = max_velocity(RIG)
    assert v_ext == pytest.approx(0.208, abs=5e-4) and v_ret == pytest.approx(0.309, abs=5e-4)
    fast = replace(RIG, {"inverter.max_speed": 3600.0})
    assert max_velocity(fast)[0] == pytest.approx(v_ext / 2)


@pytest.mark.parametrize("name", [n for n in sorted(BUILTIN) if n.startswith("18t")])
def test_scaled_18t_cycles_fit_the_rig(name: str) -> None:
    sc = scale_cycle(load_builtin(name), RIG, REFERENCE_SCALING)
    c, p = RIG.cylinder, REFERENCE_SCALING
    v_ext, v_ret = max_velocity(RIG)
    pl = -sc.force / c.area_piston
    p_max = pressure_limit(RIG, p)
    assert pl.max() <= p_max * (1 + 1e-9) and pl.min() >= -c.alpha * p_max * (1 + 1e-9)
    assert sc.v.max() <= p.velocity_fraction * v_ext * (1 + 1e-6)
    assert -sc.v.min() <= p.velocity_fraction * v_ret * (1 + 1e-6)
    assert sc.peak_power() <= p.power_fraction * RIG.inverter.power_limit * (1 + 1e-6)
    assert sc.x.min() >= p.stroke_margin - 1e-9 and sc.x.max() <= c.stroke - p.stroke_margin + 1e-9
    # the position reference is the integral of the velocity reference
    x_int = sc.x[0] + np.concatenate(([0.0], np.cumsum(0.5 * (sc.v[1:] + sc.v[:-1]) * 1e-3)))
    assert np.abs(x_int - sc.x).max() < 2e-3


def _ramp_cycle(amplitude: float, load: float, duration: float) -> LoadCycle:
    t = np.arange(0.0, duration, 0.01)
    x = 0.5 * amplitude * (1 - np.cos(2 * np.pi * t / duration))
    return LoadCycle("test", t, x, np.full_like(t, load), "force", "synthetic")


def test_long_strokes_are_shortened_in_time_with_the_velocity_kept() -> None:
    """A 1 m stroke at 0.1 m/s peak: velocity and load within limits, so only step 4 acts."""
    cyc = _ramp_cycle(1.0, -5e3, 31.4)  # v peak = pi*A/T = 0.1 m/s
    sc = scale_cycle(cyc, RIG, REFERENCE_SCALING)
    assert sc.load_scale == 1.0 and sc.velocity_scale == 1.0
    room = RIG.cylinder.stroke - 2 * REFERENCE_SCALING.stroke_margin
    assert sc.x.max() - sc.x.min() == pytest.approx(room, rel=2e-3)
    assert sc.v.max() == pytest.approx(0.1, rel=2e-2)
    assert sc.duration < 0.5 * cyc.duration


@given(st.floats(0.5, 5.0), st.floats(-400e3, -1e3))
def test_scaling_never_scales_up_and_binds_one_limit(gain: float, load: float) -> None:
    cyc = _ramp_cycle(0.2 * gain, load, 20.0)
    sc = scale_cycle(cyc, RIG, REFERENCE_SCALING)
    assert 0 < sc.load_scale <= 1.0 and 0 < sc.velocity_scale <= 1.0
    p_max = pressure_limit(RIG, REFERENCE_SCALING)
    if sc.load_scale < 1.0:
        assert (-sc.force / RIG.cylinder.area_piston).max() == pytest.approx(p_max, rel=1e-6)


def test_linear_scaling_multiplies_velocity_and_force() -> None:
    sc = to_rig(load_builtin("1.8t_dig_dump_arm"), RIG, REFERENCE_SCALING)
    half = linear_scaled(sc, 0.5, 0.25)
    np.testing.assert_allclose(half.v, 0.5 * sc.v)
    np.testing.assert_allclose(half.force, 0.25 * sc.force)
    assert half.x.max() - half.x.min() == pytest.approx(0.5 * (sc.x.max() - sc.x.min()))
    with pytest.raises(ValueError, match="expected 0 < value <= 1"):
        linear_scaled(sc, 1.5, 1.0)


def test_to_rig_refuses_a_cycle_that_does_not_fit() -> None:
    with pytest.raises(ValueError, match="expected positions within"):
        to_rig(_ramp_cycle(1.0, -1e3, 40.0), RIG, REFERENCE_SCALING)


@pytest.mark.parametrize(
    ("v", "p_load_bar", "expected"),
    [
        (0.1, (5.0, -12.0, -8.0, -5.0), ("Q1", "Q2", "Q2", "Q1")),  # band -10 / -6 bar
        (0.1, (-8.0, -8.0, -11.0, -7.0), ("Q1", "Q1", "Q2", "Q2")),
        (-0.1, (-5.0, 12.0, 8.0, 5.0), ("Q3", "Q4", "Q4", "Q3")),  # mirrored
        (-0.1, (15.0, 7.0, 5.0, 11.0), ("Q4", "Q4", "Q3", "Q4")),
    ],
)
def test_feedforward_valving_follows_the_active_hysteresis(
        v: float, p_load_bar: tuple[float, ...], expected: tuple[str, ...]) -> None:
    from hil.cycles.openloop import REFERENCE_VALVING, feedforward_commands
    from hil.plant import L

    pl = np.repeat(np.array(p_load_bar) * 1e5, 100)
    force = -pl * RIG.cylinder.area_piston
    cmds = feedforward_commands(RIG, np.full(pl.shape, v), force, valving=REFERENCE_VALVING,
                                moving_velocity=2e-3, hysteresis=(-10e5, -6e5))
    got = []
    for k in range(len(p_load_bar)):
        c = cmds[100 * k + 50]
        rod_low = c[L.C_DIFF_ROD] > 0  # piston side high: Q1 or Q4
        got.append(("Q1" if rod_low else "Q2") if v > 0 else ("Q4" if rod_low else "Q3"))
        area = RIG.cylinder.area_piston if rod_low else RIG.cylinder.area_annulus
        assert abs(c[L.C_SPEED]) > area * abs(v) / RIG.pump.displacement * 2 * np.pi * 0.9
    assert tuple(got) == expected
