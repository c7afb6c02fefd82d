"""The recorded inputs as suspects (diagnosis.inputs) on the rig model.

A recorded input is a measurement too: the truth rig runs with its real load force and
motor speed, and the recording then holds them wrong (a load cell reading 5 % low, a
speed signal time-stamped 10 ms late). The tool must name the input's error, recover it
within 15 % and restore the fit; the rivals offered are the next best singles of a
full-library diagnosis of the same recording (docs/diagnosis.md, "Recorded inputs").
"""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis.diagnosis import diagnose
from diagnosis.effects import REGISTRY
from diagnosis.inputs import WithInputs, recorded, shifted, slot, with_inputs
from diagnosis.model import full_vector
from eha_ctrl.errors import ParamError
from hil.rigmodel.model import RigProfile, load_rig_model, synthesise_rig
from recordings import Recording


def _ramp() -> Recording:
    t = np.arange(100) * 1e-3
    return Recording.from_arrays({"t": t, "u": 2.0 * t}, {"t": "s", "u": "N"}, source="<ramp>")


def test_gain_offset_and_delay_of_a_recorded_input() -> None:
    rec = _ramp()
    got = shifted(rec, "u", 0.1, 0.5, 0.01)
    t = rec.t
    inside = t >= 0.01
    assert np.allclose(got[inside], 1.1 * 2.0 * (t[inside] - 0.01) + 0.5)
    assert np.allclose(got[~inside], 1.1 * 0.0 + 0.5)  # the first value held before it
    assert np.array_equal(shifted(rec, "u", 0.0, 0.0, 0.0), rec["u"])


def test_the_rig_s_inputs_are_suspects_of_its_own_kinds() -> None:
    model = with_inputs(load_rig_model())
    ids = {e.id for e in REGISTRY.for_model(model)}
    for ch in ("speed", "i_lh_pist", "i_lh_rod", "f_lc"):
        assert {slot(k, ch) for k in ("gain", "offset", "delay")} <= ids, ch
    for ch in ("diff_pist", "diff_rod"):  # on/off: a delay only
        assert slot("delay", ch) in ids and slot("gain", ch) not in ids, ch
    off = REGISTRY.get(slot("offset", "f_lc")).params[0]
    assert (off.unit, off.lo, off.hi) == ("N", -2000.0, 2000.0)
    commanded = with_inputs(load_rig_model(drives="commanded"))
    assert slot("gain", "cmd_speed") in {e.id for e in REGISTRY.for_model(commanded)}


def test_an_input_error_is_the_inner_model_run_on_the_corrected_channel() -> None:
    inner = load_rig_model()
    model = WithInputs(inner)
    rec = synthesise_rig({}, duration=0.3, seed=2)
    vec = full_vector(model, {slot("gain", "f_lc"): 0.05})
    fixed = rec.with_channels({"f_lc": 1.05 * rec["f_lc"]}, {"f_lc": "N"})
    want = inner.simulate(full_vector(inner), fixed)
    got = model.simulate(vec, rec)
    for c in inner.outputs:
        assert np.array_equal(got[c], want[c]), c
    # made part of the model, the correction stays with it (and is named in its file)
    upd = model.with_effects({slot("gain", "f_lc"): {"gain_error": 0.05}})
    again = upd.simulate(full_vector(upd), rec)
    assert all(np.array_equal(again[c], want[c]) for c in inner.outputs)
    assert "input_gain:f_lc = 0.05" in upd.to_toml()


# truth: the recording's channel as it was corrupted; the effect and its true value
CASES = {
    "load cell 5 % low": ("f_lc", lambda r: r["f_lc"] / 1.05, slot("gain", "f_lc"), 0.05,
                          ["sensor_gain", "sensor_offset", "force_offset",
                           slot("offset", "f_lc")]),
    "speed recorded 10 ms late": ("speed", lambda r: shifted(r, "speed", 0.0, 0.0, 0.01),
                                  slot("delay", "speed"), -0.01,
                                  ["sensor_lag", "valve_lag", slot("gain", "speed")]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_wrong_recorded_input_is_named_and_measured(case: str) -> None:
    ch, corrupt, eid, truth, rivals = CASES[case]
    rec = synthesise_rig({}, duration=3.0, seed=21)
    rec = rec.with_channels({ch: corrupt(rec)}, {ch: rec.units[ch]})
    d = diagnose(load_rig_model(), rec, candidates=[eid, *rivals], max_effects=1)
    sel = d.selection
    assert sel.chosen.ids == (eid,), f"named {sel.chosen.ids}"
    main = REGISTRY.get(eid).main
    assert sel.chosen.values[eid][main] == pytest.approx(truth, rel=0.15)
    assert d.after.errors["p_pist"] < 0.2 * d.before.errors["p_pist"]
    assert d.unexplained == ()


def test_a_delay_of_a_channel_that_never_changes_is_no_candidate() -> None:
    """A delay of a constant changes nothing: there is nothing to fit (the Diff valves'
    states of a profile that never switches them)."""
    rec = synthesise_rig({}, duration=0.3, seed=2)
    model = with_inputs(load_rig_model(), rec)
    assert np.ptp(rec["diff_rod"]) == 0.0 and np.ptp(rec["f_lc"]) > 0.0
    assert not recorded(REGISTRY.get(slot("delay", "diff_rod")), rec, model)
    assert recorded(REGISTRY.get(slot("delay", "f_lc")), rec, model)
    switching = rec.with_channels({"diff_rod": (rec.t > 0.1).astype(float)}, {"diff_rod": "-"})
    assert recorded(REGISTRY.get(slot("delay", "diff_rod")), switching, model)


def test_the_profile_switches_a_diff_valve_only_while_extending() -> None:
    prof = RigProfile(speed=450.0, speed_frequency=0.25, force=-6000.0, x0=0.05,
                      p_acc0=5e5, diff_switching="rod")
    rec = synthesise_rig({}, duration=4.0, seed=3, profile=prof)
    closed = rec["cmd_diff_rod"] < 0.5
    assert closed.any() and np.all(rec["cmd_speed"][closed] > 0.0)
    assert np.ptp(rec["diff_rod"]) == 1.0 and np.ptp(rec["diff_pist"]) == 0.0
    with pytest.raises(ParamError, match="diff_switching"):
        synthesise_rig({}, duration=0.1, profile=RigProfile(diff_switching="both"))


@pytest.mark.slow
def test_a_diff_valve_state_recorded_late_is_named_and_measured() -> None:
    """An on/off state reaches the replay as a step at a whole sample: its cost is a
    staircase in the delay, and the fit starts from a grid over the bound. From the delay
    starts of an analogue input alone it stalls on a step near 5 ms."""
    prof = RigProfile(speed=450.0, speed_frequency=0.25, force=-6000.0,
                      force_amplitude=3000.0, x0=0.05, p_acc0=5e5, diff_switching="rod")
    rec = synthesise_rig({}, duration=6.0, seed=23, profile=prof)
    rec = rec.with_channels({"diff_rod": shifted(rec, "diff_rod", 0.0, 0.0, 0.01)},
                            {"diff_rod": "-"})
    eid = slot("delay", "diff_rod")
    assert len(REGISTRY.get(eid).starts) > 50
    d = diagnose(load_rig_model(), rec, candidates=[eid, "diff_valve_rated_flow", "valve_lag"],
                 max_effects=1)
    assert d.selection.chosen.ids == (eid,)
    assert d.selection.chosen.values[eid]["delay"] == pytest.approx(-0.01, rel=0.15)
    assert d.unexplained == ()
