"""The rig model adapter (replay of hil.plant.Plant) on synthetic rig recordings."""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis.diagnosis import diagnose
from diagnosis.effects import REGISTRY
from diagnosis.model import full_vector
from hil.rigmodel.model import load_rig_model, synthesise_rig

CANDIDATES = ["coulomb_friction", "force_offset", "cylinder_leakage"]


def test_rig_supports_hydraulic_effects_and_not_emps_only_ones() -> None:
    ids = {e.id for e in REGISTRY.for_model(load_rig_model())}
    assert {"pump_leakage", "cylinder_leakage", "entrained_air", "pipe_loss",
            "check_valve_cracking", "accumulator_precharge", "valve_lag", "rig_compliance"} <= ids
    assert not {"motor_lag", "valve_dead_time"} & ids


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


# hidden hydraulic effects: dotted rig key, change, effect id, main parameter and its truth
HYDRAULIC = {
    "cylinder_leakage": ("cylinder.leakage", 2e-12),
    "pump_leakage": ("pump.leakage", 3e-12),
    "pipe_loss": ("cylinder.hose_c2", 1e13),
    # 0.2 % free air: the chambers at a few bar are several times softer, the loaded one
    # hardly (about 3 % NRMSE on the pressures before)
    "entrained_air": ("oil.air_fraction", 0.002),
}
# with both load-holding valves open (the synthetic profile), the pump's A-B leakage and
# the cylinder's cross-port leakage are hydraulically in parallel: either may be named,
# the other must then be listed as equally supported
TWINS = {"pump_leakage": "cylinder_leakage", "cylinder_leakage": "pump_leakage"}
# the competing explanations each case is tested against (a subset, to keep the test short)
RIVALS = ["cylinder_leakage", "pump_leakage", "entrained_air", "coulomb_friction"]


@pytest.mark.slow
@pytest.mark.parametrize("effect_id", sorted(HYDRAULIC))
def test_hidden_hydraulic_effect_is_found(effect_id: str) -> None:
    from eha_ctrl import paramfile

    model = load_rig_model()
    key, delta = HYDRAULIC[effect_id]
    base = paramfile.flatten(model.rig)[key]
    rec = synthesise_rig({key: base + delta}, duration=3.0, seed=4)
    cands = sorted({effect_id, *RIVALS})
    d = diagnose(model, rec, candidates=cands, max_effects=1)
    sel = d.selection
    named = sel.chosen.ids
    if effect_id in TWINS and named == (TWINS[effect_id],):
        fit = next(a for a in sel.alternatives if a.ids == (effect_id,))
    else:
        assert named == (effect_id,), f"named {named}"
        fit = sel.chosen
    main = REGISTRY.get(effect_id).main
    assert fit.values[effect_id][main] == pytest.approx(delta, rel=0.15)
    assert d.after.errors["p_pist"] < d.before.errors["p_pist"]


@pytest.mark.slow
def test_hidden_valve_lag_is_found_when_the_valves_switch() -> None:
    model = load_rig_model()
    tau = model.rig.lh_valve.time_constant
    rec = synthesise_rig({"lh_valve.time_constant": tau + 0.02}, duration=3.0, seed=4,
                         valve_period=1.0)
    reg = model.regimes(rec)
    assert 0 < reg["around valve switching"].mean() < 0.5
    d = diagnose(model, rec, candidates=["valve_lag", "cylinder_leakage"], max_effects=1)
    assert d.selection.chosen.ids == ("valve_lag",)
    assert d.selection.chosen.values["valve_lag"]["tau"] == pytest.approx(0.02, rel=0.15)
    assert d.after.errors["p_pist"] < 0.5 * d.before.errors["p_pist"]


@pytest.mark.slow
def test_the_noise_test_passes_a_clean_recording_and_not_a_truth_outside_the_model() -> None:
    """The noise test of :func:`diagnosis.locate.unexplained` on the nominal model's
    residual: a clean recording (truth = model, sensor noise and quantisation) leaves
    nothing above the noise; load-holding valves with 30 % less flow than the data sheet
    leave a residual far above it."""
    from diagnosis import locate as loc

    model = load_rig_model()

    def left(rec):  # noqa: ANN001, ANN202
        sim = model.simulate(full_vector(model), rec)
        res = loc.residuals(sim, rec, [c for c in model.outputs if c in rec.channels])
        return loc.unexplained(res, rec, model.regimes(rec))

    assert left(synthesise_rig({}, duration=3.0, seed=11)) == []
    flow = model.rig.lh_valve.rated_flow
    got = left(synthesise_rig({"lh_valve.rated_flow": 0.7 * flow}, duration=3.0, seed=13))
    assert "x" in [u["channel"] for u in got]
    assert max(u["rms_ratio"] for u in got) > 3.0
