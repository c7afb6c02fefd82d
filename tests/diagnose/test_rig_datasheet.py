"""Data-sheet values as suspects: a hidden error of a component's nominal parameter.

Each recording comes from the truth rig (rig mode, sensor noise and quantisation on) with
one data-sheet value off: the load-holding or the Diff valves' rated flow, the pump's
displacement, the chambers' dead volume, the oil's bulk modulus. The tool must name the
effect, recover the relative error within 15 % and improve the fit.

The rivals offered beside each effect are the next best single effects of a diagnosis of
the same recording with the whole library (every supported effect, singles), so the test
is the full-library decision at a fraction of its time; the full-library figures are in
docs/diagnosis.md ("Data-sheet values").
"""

from __future__ import annotations

import pytest

from diagnosis.diagnosis import diagnose
from diagnosis.effects import REGISTRY
from eha_ctrl import paramfile
from hil.rigmodel.model import RELATIVE_SLOTS, RigProfile, load_rig_model, synthesise_rig

# Diff_rod open under a pushing force: the differential flow (A_pist - A_ann)*v passes the
# valve (as in test_rig_concealed.py)
DIFF_ROD = RigProfile(diff_rod=True, speed=450.0, speed_frequency=0.2, force=-6000.0,
                      force_amplitude=3000.0, x0=0.05, p_acc0=5e5)
# effect id -> (rig key, truth factor on its value, profile, rivals)
CASES = {
    "lh_valve_rated_flow": ("lh_valve.rated_flow", 0.7, None,
                            ["pipe_loss", "viscous_friction"]),
    "diff_valve_rated_flow": ("diff_valve.rated_flow", 0.5, DIFF_ROD,
                              ["rig_compliance", "dead_volume"]),
    "pump_displacement": ("pump.displacement", 0.95, None,
                          ["dead_volume", "bulk_modulus", "sensor_offset"]),
    "dead_volume": ("cylinder.dead_volume", 2.0, None, ["bulk_modulus", "force_offset"]),
    "bulk_modulus": ("oil.bulk_modulus", 0.7, None, ["dead_volume", "entrained_air"]),
}
# a larger dead volume and a softer oil both soften the chambers; with the rod this far
# out the two are within the tie band and listed as alternatives of each other
TWINS = {"dead_volume": "bulk_modulus", "bulk_modulus": "dead_volume"}


def test_every_data_sheet_effect_is_a_relative_error_of_a_rig_key() -> None:
    model = load_rig_model()
    supported = {e.id: e for e in REGISTRY.for_model(model)}
    for eid in CASES:
        eff = supported[eid]
        (slot,) = eff.slots
        assert slot in RELATIVE_SLOTS
        (p,) = eff.params
        assert p.unit == "-" and p.lo < 0.0 < p.hi
    # the relative error scales the key of the rig file, whatever its nominal value
    flat = paramfile.flatten(model.rig)
    vec = {**model.slots, "lh_rated_flow": -0.25}
    assert paramfile.flatten(model._rig_with(vec))["lh_valve.rated_flow"] == pytest.approx(
        0.75 * flat["lh_valve.rated_flow"])


@pytest.mark.slow
@pytest.mark.parametrize("effect_id", sorted(CASES))
def test_hidden_data_sheet_error_is_found(effect_id: str) -> None:
    model = load_rig_model()
    key, factor, profile, rivals = CASES[effect_id]
    base = paramfile.flatten(model.rig)[key]
    rec = synthesise_rig({key: factor * base}, duration=3.0, seed=4, profile=profile)
    d = diagnose(model, rec, candidates=[effect_id, *rivals], max_effects=1)
    sel = d.selection
    assert sel.chosen.ids == (effect_id,), f"named {sel.chosen.ids}"
    main = REGISTRY.get(effect_id).main
    assert sel.chosen.values[effect_id][main] == pytest.approx(factor - 1.0, rel=0.15)
    assert sel.chosen.heldout_gain_pct >= 2.0
    # where the effect shows: the Diff valve in the rod-side flow, the others everywhere
    for c in ("p_rod", "p_B") if effect_id == "diff_valve_rated_flow" else ("p_pist", "p_rod"):
        assert d.after.errors[c] < 0.5 * d.before.errors[c], c
    alts = {a.ids for a in sel.alternatives}
    assert alts <= {(TWINS[effect_id],)} if effect_id in TWINS else not alts
