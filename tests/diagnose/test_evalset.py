"""The evaluation set of the rig diagnosis (hil.rigmodel.evalset): what it holds and how
its figures are counted. The diagnosis of the set itself is bench/diagnose.py's job."""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis.effects import REGISTRY
from diagnosis.inputs import with_inputs
from hil.rigmodel.evalset import (
    EVALUATION,
    KINDS,
    SPENT_SEEDS,
    TUNING,
    TUNING_SCALE,
    Concealed,
    rates,
)
from hil.rigmodel.model import load_rig_model

#: the seeds of the test recordings the selection rule was tuned on (tests/diagnose)
TUNING_SEEDS = {1, 2, 3, 4, 5, 7, 11, 12, 13, 21}


def test_the_evaluation_set_is_apart_from_the_tuning_recordings() -> None:
    assert {e.kind for e in EVALUATION} == set(KINDS)
    assert not {e.seed for e in EVALUATION} & (TUNING_SEEDS | SPENT_SEEDS)
    assert len({(e.name, e.seed) for e in EVALUATION}) == len(EVALUATION)
    supported = {e.id for e in REGISTRY.for_model(with_inputs(load_rig_model()))}
    for e in EVALUATION:
        assert set(e.expect) <= supported, e.name
        assert (e.kind == "pair") == (len(e.expect) == 2), e.name
        assert (e.kind in ("clean", "outside")) == (not e.expect), e.name


def test_the_tuning_set_is_the_evaluation_set_larger_on_other_seeds() -> None:
    assert len(TUNING) == len(EVALUATION)
    assert not {e.seed for e in TUNING} & {e.seed for e in EVALUATION}
    assert not {e.seed for e in TUNING} & TUNING_SEEDS
    s = TUNING_SCALE
    for t, e in zip(TUNING, EVALUATION, strict=True):
        assert (t.kind, t.profile, t.duration, t.acquisition) == (
            e.kind, e.profile, e.duration, e.acquisition)
        assert t.expect == pytest.approx({k: s * v for k, v in e.expect.items()})
        assert t.adds == pytest.approx({k: s * v for k, v in e.adds.items()})
        assert t.factors == pytest.approx({k: 1 + s * (f - 1) for k, f in e.factors.items()})
        assert t.sensor == pytest.approx(tuple(s * v for v in e.sensor))
    big = next(t for t in TUNING if t.expect.get("coulomb_friction") and t.kind == "single")
    assert big.adds["friction.coulomb_pos"] == big.expect["coulomb_friction"]


def test_the_set_holds_every_effect_pairs_clean_and_outside_recordings() -> None:
    # every effect of the library (with the recorded inputs' gain, offset and delay, the
    # Diff valves' states included) once at least
    supported = {e.id for e in REGISTRY.for_model(with_inputs(load_rig_model()))}
    found = {k for e in EVALUATION for k in e.expect}
    assert supported - found == set()
    kinds = [e.kind for e in EVALUATION]
    assert (kinds.count("pair"), kinds.count("clean"), kinds.count("outside")) == (10, 10, 5)
    assert len(EVALUATION) == 72


def test_every_kind_is_also_acquired_from_a_truth_that_is_not_the_model() -> None:
    acquired = [e for e in EVALUATION if e.acquisition is not None]
    assert {e.kind for e in acquired} == set(KINDS)
    assert all(e.name.startswith("acquired") for e in acquired)
    model = load_rig_model()
    entry = next(e for e in acquired if e.kind == "clean")
    same = Concealed(entry.name, entry.kind, profile=entry.profile, duration=entry.duration,
                     seed=entry.seed)  # the same recording, the model's own run as truth
    a, b = entry.recording(model), same.recording(model)
    assert set(a.channels) == set(b.channels)
    # a finer plant and the pressure sensors' bandwidth: p_pist differs beyond its noise
    assert not np.allclose(a["p_pist"], b["p_pist"], atol=3 * 2e3)


def test_a_corrupted_input_is_what_its_correction_undoes() -> None:
    model = load_rig_model()
    truth = Concealed("clean", "clean", seed=122).recording(model)
    low = Concealed("low", "single", corrupt={"f_lc": (0.04, 0.0, 0.0)}, seed=122)
    assert np.allclose(1.04 * low.recording(model)["f_lc"], truth["f_lc"])
    late = Concealed("late", "single", corrupt={"speed": (0.0, 0.0, -0.01)}, seed=122)
    # recorded 10 ms late: sample k holds the truth of sample k - 10
    assert np.allclose(late.recording(model)["speed"][10:], truth["speed"][:-10])


def test_rates_count_sets_parameters_clean_claims_and_outside_reports() -> None:
    def r(kind: str, expected: list[str], named: list[str], ok: list[bool],
          unexplained: list[str], equal: bool = False) -> dict:
        return {"kind": kind, "expected": expected, "named": named,
                "right_set": set(named) == set(expected),
                "right_set_among_equals": set(named) == set(expected) or equal,
                "params": {e: {"within_15_pct": o} for e, o in zip(expected, ok, strict=False)
                           if e in named},
                "unexplained": unexplained, "wall_s": 1.0}

    got = rates([r("clean", [], [], [], []), r("clean", [], ["extra_mass"], [], []),
                 r("single", ["a"], ["a"], [True], []), r("pair", ["a", "b"], ["a"], [False], []),
                 r("single", ["c"], ["d"], [], [], equal=True),
                 r("outside", [], ["x"], [], ["p_A"]), r("outside", [], [], [], [])])
    assert got["recordings"] == 7
    assert got["right_set_pct"] == pytest.approx(40.0)  # 2 of the 5 inside
    # the true set of the last single is an equally supported alternative
    assert got["right_set_among_equals_pct"] == pytest.approx(60.0)
    assert got["param_within_15_pct"] == pytest.approx(100.0 / 4)  # 1 of 4 expected
    assert got["clean_claims"] == 1
    assert got["unexplained_reported_pct"] == pytest.approx(50.0)
    assert got["wall_s"] == 7.0
