"""The rig model adapter (replay of hil.plant.Plant) on synthetic rig recordings."""

from __future__ import annotations

import numpy as np
import pytest

from hil.diagnose.diagnosis import diagnose
from hil.diagnose.effects import REGISTRY
from hil.diagnose.model import full_vector
from hil.diagnose.rig import load_rig_model, synthesise_rig

CANDIDATES = ["coulomb_friction", "force_offset", "cylinder_leakage"]


def test_rig_supports_hydraulic_effects_and_not_emps_only_ones() -> None:
    ids = {e.id for e in REGISTRY.for_model(load_rig_model())}
    assert {"pump_leakage", "cylinder_leakage", "entrained_air", "pipe_loss",
            "check_valve_cracking", "accumulator_precharge", "valve_lag"} <= ids
    assert "motor_lag" not in ids and "rig_compliance" not in ids


def test_replay_reproduces_a_reference_rig_recording() -> None:
    rec = synthesise_rig({}, duration=2.0, seed=1)
    model = load_rig_model()
    out = model.simulate(full_vector(model), rec)
    for c in ("p_pist", "p_rod", "x"):
        assert np.sqrt(np.mean((out[c] - rec[c]) ** 2)) < 0.02 * np.std(rec[c]), c


@pytest.mark.slow
def test_hidden_rig_friction_is_found() -> None:
    model = load_rig_model()
    fc = model.rig.friction.coulomb_pos
    rec = synthesise_rig({"friction.coulomb_pos": fc + 300.0, "friction.coulomb_neg": fc + 300.0},
                         duration=3.0, seed=3)
    d = diagnose(model, rec, candidates=CANDIDATES, max_effects=1)
    assert d.selection.chosen.ids == ("coulomb_friction",)
    assert d.selection.chosen.values["coulomb_friction"]["Fc"] == pytest.approx(300.0, rel=0.15)
    assert d.after.errors["p_pist"] < 0.5 * d.before.errors["p_pist"]
    toml = d.updated.to_toml()
    assert f"coulomb_pos = {fc + d.selection.chosen.values['coulomb_friction']['Fc']!r}" in toml
