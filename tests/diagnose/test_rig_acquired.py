"""The rig diagnosis against a truth that is not the diagnosis model's own run.

The truth (:class:`hil.rigmodel.model.Acquisition`) integrates the plant's equations with
scipy's Radau at a tight tolerance (not the fixed-step plant the model replays with), four
times finer than the recording, with the drives and the rig's force control at their own
rate, low-passes the
pressure sensors at 1.5 kHz, samples every channel with +-50 us of jitter but stamps it on
the nominal grid, then adds the sensors' noise and quantisation. The diagnosis replays it at
the recording's rate with its noiseless sensors, given the transmitters' data-sheet
bandwidth as the rig file would state it, with the whole library (the candidates and the
unused channels' points of entry), up to pairs. Nothing may be claimed on the clean
recording; a hidden Coulomb friction must be named alone and recovered within 15 %.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from diagnosis.diagnosis import diagnose
from eha_ctrl import paramfile
from hil.rigmodel.evalset import FAST_SINE
from hil.rigmodel.model import Acquisition, RigModel, load_rig_model, synthesise_rig

SEED = 52  # no other test or the evaluation set uses it


def _recording(changes: dict[str, float]):
    return synthesise_rig(changes, duration=3.0, seed=SEED, acquisition=Acquisition())


def _model() -> RigModel:
    """The reference rig as the acquired rig's file states it (its transmitters' bandwidth)."""
    base = load_rig_model()
    return replace(base, rig=Acquisition().rig_file(base.rig))


def test_the_acquired_truth_differs_from_the_plant_s_own_recording() -> None:
    own = synthesise_rig({}, duration=0.5, seed=SEED)
    acq = synthesise_rig({}, duration=0.5, seed=SEED, acquisition=Acquisition())
    assert own.names == acq.names and np.allclose(own.t, acq.t, rtol=0, atol=1e-9)
    for c in ("p_pist", "x", "speed", "f_lc"):
        assert not np.array_equal(own[c], acq[c]), c
        # the same run within its sensors' noise
        assert np.sqrt(np.mean((own[c] - acq[c]) ** 2)) < 0.05 * np.ptp(own[c]), c
    with pytest.raises(Exception, match="substeps"):
        Acquisition(substeps=0)


@pytest.mark.slow
def test_a_clean_acquired_recording_names_nothing() -> None:
    d = diagnose(_model(), _recording({}), max_effects=2)
    assert d.selection.nothing_missing, d.selection.chosen.ids
    # what the replay cannot follow (the sensors' bandwidth, the jitter) may be reported as
    # unexplained, but only as short windows holding little of a channel's residual
    assert all(u["share_pct"] < 10.0 for u in d.unexplained), d.unexplained


@pytest.mark.slow
def test_coulomb_friction_is_found_in_an_acquired_recording() -> None:
    flat = paramfile.flatten(load_rig_model().rig)
    keys = ("friction.coulomb_pos", "friction.coulomb_neg")
    d = diagnose(_model(), _recording({k: flat[k] + 200.0 for k in keys}), max_effects=2)
    assert d.selection.chosen.ids == ("coulomb_friction",), d.selection.chosen.ids
    assert d.selection.chosen.values["coulomb_friction"]["Fc"] == pytest.approx(200.0, rel=0.15)
    assert d.after.errors["x"] < 0.2 * d.before.errors["x"]


def test_the_transmitters_data_sheet_bandwidth_predicts_the_acquired_pressures() -> None:
    """The replay with the rig file's 1.5 kHz transmitters follows the acquired pressures
    of a fast sine closer than with ideal ones, within twice the sensors' noise (what is
    left is mostly the sampling jitter)."""
    rec = synthesise_rig({}, duration=1.0, seed=SEED, profile=FAST_SINE,
                         acquisition=Acquisition())
    params = load_rig_model().slots
    noise = load_rig_model().rig.sensors.pressure_noise
    ideal = load_rig_model().simulate(params, rec)
    sheet = _model().simulate(params, rec)
    for c in ("p_pist", "p_rod", "p_A", "p_B"):
        e_ideal = np.sqrt(np.mean((ideal[c] - rec[c]) ** 2))
        e_sheet = np.sqrt(np.mean((sheet[c] - rec[c]) ** 2))
        assert e_sheet < 0.7 * e_ideal and e_sheet < 2.0 * noise, (c, e_sheet, e_ideal)


def test_a_parts_per_million_data_sheet_error_is_no_finding() -> None:
    from diagnosis.effects import REGISTRY
    from diagnosis.fit import material

    disp = REGISTRY.get("pump_displacement")  # typical magnitude 1 %
    assert not material(disp, -3.3e-5)  # what the clean acquired recording was credited with
    assert material(disp, -0.0005) and material(disp, 0.04)
    leak = REGISTRY.get("pump_leakage")  # the evaluation set's smallest true effect
    assert material(leak, 2e-12)


@pytest.mark.slow
def test_a_clean_recording_with_valves_switching_names_no_valve_lag() -> None:
    """The replay interpolates the measured coil currents within a period; held, each
    sample acted half a period early, and a 0.4 ms valve lag paid 16 % held-out on this
    clean recording (the tuning set's, seed 105)."""
    from hil.rigmodel.evalset import TUNING

    entry = next(e for e in TUNING if e.name.startswith("clean, valves switching"))
    assert entry.kind == "clean" and entry.seed == 105
    d = diagnose(load_rig_model(), entry.recording(load_rig_model()), max_effects=2)
    assert d.selection.nothing_missing, d.selection.chosen.ids
    lag = next(f for f in d.selection.singles if f.ids == ("valve_lag",))
    assert lag.heldout_gain_pct < 2.0, lag.heldout_gain_pct
