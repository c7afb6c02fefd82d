"""Unused channels as suspects: a recorded channel that acts on the system at a point of
entry the model declares (diagnosis.inputs, "Points of entry").

The channel's name and unit say nothing the tool may rely on: on the EMPS-like axis the
truth is pushed by a force of 8 N per unit of a recorded channel "pulses" (unit "?",
as a MAT file gives it); the model has no such input. The tool must find
``entry:pulses>force``, recover the gain within 15 % and restore the fit. The same
recording with a channel of the same kind that does *not* act must get no claim.
"""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis.diagnosis import diagnose
from diagnosis.effects import REGISTRY
from diagnosis.emps import load_model
from diagnosis.inputs import entry_slot, unused_channels, with_inputs
from diagnosis.synth import MoveProfile, synthesise
from recordings import Recording

PROFILE = MoveProfile(duration=8.0)
NOISE = 1e-6  # [m] position noise inside the loop
RESOLUTION = 1e-6  # [m] sensor quantisation
GAIN = 8.0  # [N per unit of "pulses"]


def pulses(n: int, dt: float, seed: int) -> np.ndarray:
    """Force pulses of 0.2-0.5 s and +-1 to 3 units at random times, smoothed over 20 ms
    (an actuator, not a step), on about a third of the time."""
    rng = np.random.default_rng(seed)
    u = np.zeros(n)
    k = int(rng.uniform(0.3, 0.8) / dt)
    while k < n:
        w = int(rng.uniform(0.2, 0.5) / dt)
        u[k:k + w] = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 3.0)
        k += w + int(rng.uniform(0.4, 1.2) / dt)
    m = int(0.02 / dt)
    return np.convolve(u, np.ones(m) / m)[:n]


def _recording(acting: bool, seed: int = 31) -> Recording:
    n = int(round(PROFILE.duration / PROFILE.dt))
    u = pulses(n, PROFILE.dt, seed)
    rec = synthesise({}, noise=NOISE, resolution=RESOLUTION, profile=PROFILE, seed=seed,
                     external_force=GAIN * u if acting else None)
    return rec.with_channels({"pulses": u}, {"pulses": "?"})


def test_only_analogue_channels_that_are_no_copies_are_offered() -> None:
    t = np.arange(2000) * 1e-3
    rng = np.random.default_rng(1)
    smooth = np.convolve(rng.normal(size=t.size), np.ones(50) / 50, mode="same")
    names = ("t", "qg", "qm", "vir", "analogue", "flag", "counter", "copy", "crc")
    rec = Recording.from_arrays(
        {"t": t, "qg": np.sin(t), "qm": np.sin(t), "vir": np.cos(t),
         "analogue": smooth, "flag": (t > 1.0).astype(float),
         "counter": np.arange(t.size) % 8, "copy": 2.0 * np.sin(t) + 1.0,
         "crc": rng.integers(0, 256, t.size).astype(float)},
        dict.fromkeys(names, "?"), source="<channels>")
    got = unused_channels(load_model(), rec)
    assert list(got) == ["analogue"]
    assert got["analogue"] == pytest.approx(float(np.sqrt(np.mean(rec["analogue"] ** 2))))
    model = with_inputs(load_model(), rec)
    eff = REGISTRY.get(entry_slot("analogue", "force"))
    assert eff in REGISTRY.for_model(model) and eff.screen_first
    assert (eff.params[0].unit, eff.params[0].hi) == ("N", 100.0)


@pytest.mark.slow
def test_a_channel_that_acts_as_a_force_is_found_with_its_gain() -> None:
    rec = _recording(acting=True)
    d = diagnose(load_model(), rec, max_effects=2)
    eid = entry_slot("pulses", "force")
    assert eid in d.selection.chosen.ids, d.selection.chosen.ids
    amp = d.selection.chosen.values[eid]["amplitude"]
    gain = amp / float(np.sqrt(np.mean(rec["pulses"] ** 2)))
    assert gain == pytest.approx(GAIN, rel=0.15)
    assert d.after.errors["qm"] < 0.5 * d.before.errors["qm"]
    # the update keeps the gain: a new recording with the same channel is predicted right
    other = _recording(acting=True, seed=32)
    model = d.updated
    sim = model.simulate({**{p.name: p.value for p in model.params}, **model.slots}, other)
    nominal = with_inputs(load_model(), other)
    base = nominal.simulate({**{p.name: p.value for p in nominal.params}, **nominal.slots},
                            other)
    err = float(np.sqrt(np.mean((sim["qm"] - other["qm"]) ** 2)))
    err0 = float(np.sqrt(np.mean((base["qm"] - other["qm"]) ** 2)))
    assert err < 0.3 * err0
    assert f"{eid} = " in model.to_toml()


@pytest.mark.slow
def test_a_channel_that_does_not_act_is_not_claimed() -> None:
    d = diagnose(load_model(), _recording(acting=False), max_effects=2)
    assert d.selection.nothing_missing, d.selection.chosen.ids
    eid = entry_slot("pulses", "force")
    assert (eid,) in d.selection.screened  # it was a candidate and was screened


def test_a_response_the_model_computes_is_listed_but_never_offered_as_an_entry() -> None:
    # The rig's measured replay computes the drive's torque and DC-link current (to
    # follow the recorded speed against the pump's pressures) without comparing them:
    # fed back as a force they would carry the recording's deviation back in.
    from diagnosis.report import summary
    from hil.rigmodel.model import load_rig_model, synthesise_rig

    rec = synthesise_rig({}, duration=1.0, seed=2)
    model = load_rig_model()
    assert set(model.responses) == {"torque", "i_dc"}
    offered = unused_channels(model, rec)
    assert {"torque", "i_dc"} <= set(offered)  # analogue, and no copy of one channel
    wrapped = with_inputs(model, rec)
    assert not {"torque", "i_dc"} & set(wrapped.entries)
    ids = {e.id for e in REGISTRY.for_model(wrapped)}
    assert entry_slot("torque", "force") not in ids
    d = diagnose(model, rec, candidates=["coulomb_friction"], max_effects=1, workers=1)
    listed = {u["name"]: u["response"] for u in summary(d)["unused_channels"]}
    assert listed["torque"] is True and listed["i_dc"] is True
