"""The fits replay only the training part (diagnosis.fit.Problem.train_recording): the same
training residual as a replay of the whole recording, for every model that declares its
lookahead, including a recorded input read ahead by a negative delay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from diagnosis import emps
from diagnosis.effects import REGISTRY
from diagnosis.fit import make_problem
from diagnosis.inputs import DELAY_BOUND, slot, with_inputs
from diagnosis.model import compose, full_vector
from diagnosis.synth import MoveProfile, synthesise
from hil.rigmodel.model import load_rig_model, synthesise_rig
from recordings import from_emps_mat

EMPS = Path("/work/shared/data/emps/DATA_EMPS.mat")


def _same_training_residual(model, rec, vec, free_nominal: bool = False) -> None:
    prob = make_problem(model, rec, free_nominal=free_nominal)
    if free_nominal:
        vec = dict(prob.base)
    part = prob.train_recording
    assert part.n < rec.n  # the held-out part is not replayed
    assert part.n >= int(prob.train.sum()) + round(model.lookahead / rec.dt)
    short = prob.weighted(model.simulate(vec, part), prob.train)
    whole = prob.weighted(model.simulate(vec, rec), prob.train)
    np.testing.assert_array_equal(short, whole)


def test_rig_replay_of_the_training_part_gives_the_training_residual() -> None:
    rec = synthesise_rig({"friction.coulomb_pos": 900.0}, duration=1.5, seed=11)
    model = with_inputs(load_rig_model(), rec)
    assert model.lookahead == pytest.approx(DELAY_BOUND)
    effects = [REGISTRY.get("coulomb_friction")]
    vec = compose(model, effects, {"coulomb_friction": {"Fc": 250.0}}, full_vector(model))
    vec[slot("delay", "f_lc")] = -0.8 * DELAY_BOUND  # the load force read 40 ms ahead
    vec[slot("gain", "speed")] = 0.03
    _same_training_residual(model, rec, vec)


def test_emps_replay_of_the_training_part_gives_the_training_residual() -> None:
    rec = synthesise({"coulomb_friction": {"Fc": 15.0}}, profile=MoveProfile(duration=3.0),
                     seed=5)
    model = emps.load_model()
    vec = full_vector(model)
    _same_training_residual(model, rec, vec)
    wrapped = with_inputs(model, rec)  # the unused channels' points of entry
    _same_training_residual(wrapped, rec, full_vector(wrapped))


@pytest.mark.skipif(not EMPS.is_file(), reason=f"needs the EMPS dataset at {EMPS}")
def test_measured_emps_recording_replays_its_training_part_exactly() -> None:
    # its time base is not an exact multiple of the period: the part keeps the period of
    # the whole recording, else its replay steps with a period a few 1e-15 s off
    rec = from_emps_mat(EMPS)
    model = with_inputs(emps.load_model(), rec)
    _same_training_residual(model, rec, None, free_nominal=True)


def test_a_model_without_a_lookahead_replays_the_whole_recording() -> None:
    rec = synthesise({}, profile=MoveProfile(duration=2.0), seed=2)

    class Opaque:  # a model that says nothing of how far ahead its replay reads
        def __init__(self, inner):
            self._inner = inner

        def __getattr__(self, name):
            if name == "lookahead":
                raise AttributeError(name)
            return getattr(self._inner, name)

    prob = make_problem(Opaque(emps.load_model()), rec)
    assert prob.train_recording is rec
