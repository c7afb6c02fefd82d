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
from diagnosis.inputs import WithInputs, shifted, slot, with_inputs
from diagnosis.model import full_vector
from hil.rigmodel.model import load_rig_model, synthesise_rig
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
