"""Concealed effects: synthetic EMPS-like recordings with one effect hidden under noise.

Each truth effect is small (a few newtons against ~2 N of force noise from the in-loop
sensor noise and quantisation); the tool must name it, recover its main parameter within
15 % and improve the fit. On recordings of the nominal model itself it must name nothing.
"""

from __future__ import annotations

import pytest

from diagnosis.diagnosis import diagnose
from diagnosis.emps import load_model
from diagnosis.synth import MoveProfile, synthesise

PROFILE = MoveProfile(duration=8.0)
NOISE = 1e-6  # [m] position noise inside the loop
RESOLUTION = 1e-6  # [m] sensor quantisation

CASES = {
    "coulomb_friction": {"Fc": 5.0},
    "stribeck_friction": {"Fc": 5.0, "Fs_minus_Fc": 12.0, "vs": 0.01},
    # while moving, asymmetric Coulomb friction equals symmetric friction plus an offset;
    # only standstill tells them apart, so the asymmetry must show there beyond the
    # selection's 2 % tie band (otherwise coulomb_friction + force_offset is reported)
    "asymmetric_friction": {"Fc_pos": 15.0, "Fc_neg": 3.0},
    "viscous_friction": {"dFv": 25.0},
    "extra_mass": {"dM": 10.0},
    "force_offset": {"F0": 2.0},
    "sensor_gain": {"g": 0.03},
    "sensor_lag": {"tau": 0.001},
}


def _run(truth: dict[str, dict[str, float]], seed: int):
    rec = synthesise(truth, noise=NOISE, resolution=RESOLUTION, profile=PROFILE, seed=seed)
    return diagnose(load_model(), rec, max_effects=2)


@pytest.mark.slow
@pytest.mark.parametrize("effect_id", sorted(CASES))
def test_concealed_effect_is_named_and_recovered(effect_id: str) -> None:
    truth = CASES[effect_id]
    d = _run({effect_id: truth}, seed=5)
    chosen = d.selection.chosen
    assert chosen.ids == (effect_id,), f"named {chosen.ids}"
    from diagnosis.effects import REGISTRY

    main = REGISTRY.get(effect_id).main
    assert chosen.values[effect_id][main] == pytest.approx(truth[main], rel=0.15)
    for c in d.before.errors:
        assert d.after.errors[c] < d.before.errors[c]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12])
def test_clean_recording_names_nothing(seed: int) -> None:
    d = _run({}, seed=seed)
    assert d.selection.nothing_missing, f"named {d.selection.chosen.ids}"
    assert d.effects == []


@pytest.mark.slow
def test_sensor_offset_is_not_claimed_because_it_is_unobservable() -> None:
    # the axis dynamics do not depend on absolute position and the run starts from the
    # measured position, so a constant sensor offset leaves no trace (see diagnosis.emps)
    d = _run({"sensor_offset": {"x0": 0.002}}, seed=7)
    assert d.selection.nothing_missing


@pytest.mark.slow
def test_clean_recording_names_nothing_with_calibrated_nominal() -> None:
    rec = synthesise({}, noise=NOISE, resolution=RESOLUTION, profile=PROFILE, seed=13)
    d = diagnose(load_model(), rec, max_effects=2, calibrate=True)
    assert d.selection.nothing_missing, f"named {d.selection.chosen.ids}"
