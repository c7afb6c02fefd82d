"""What a fit replays. A training residual is replayed once per parameter vector (the
problem remembers it and hands out copies), and an extra start that begins above the best
optimum found costs one replay, not a fit; an effect whose starts are tried in every set
(the extra mass) leaves the local minimum a warm start lies in. The real rig model on
short synthesised recordings."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from diagnosis import fit
from diagnosis.effects import REGISTRY
from hil.rigmodel.model import RigModel, load_rig_model, synthesise_rig

MODEL = load_rig_model()
REC = synthesise_rig({}, duration=3.0, seed=5, valve_period=1.0)


def _counting(monkeypatch: pytest.MonkeyPatch) -> Callable[[], int]:
    calls = [0]
    real = RigModel.simulate

    def simulate(self: RigModel, params, recording):  # type: ignore[no-untyped-def]
        calls[0] += 1
        return real(self, params, recording)

    monkeypatch.setattr(RigModel, "simulate", simulate)
    return lambda: calls[0]


def test_a_training_residual_is_replayed_once_per_vector(
        monkeypatch: pytest.MonkeyPatch) -> None:
    prob = fit.make_problem(MODEL, REC)
    calls = _counting(monkeypatch)
    vec = dict(prob.base)
    first = prob.train_residual(vec)
    first[:] = 0.0  # a caller's change stays its own
    again = prob.train_residual(dict(vec))
    assert calls() == 1
    direct = prob.weighted(MODEL.simulate(vec, prob.train_recording), prob.train)
    np.testing.assert_array_equal(again, np.where(np.isfinite(direct), direct, 1e6))
    other = dict(vec, **{"valve_tau": 0.01})
    prob.train_residual(other)
    assert calls() == 3  # the direct replay above, and the new vector


@pytest.mark.parametrize("effect_id", ["valve_lag", "sensor_lag"])
def test_an_extra_start_above_the_best_optimum_costs_one_replay(
        monkeypatch: pytest.MonkeyPatch, effect_id: str) -> None:
    """On a clean recording the neutral start's optimum is the best: each extra start
    begins above it and is checked with one replay; the fit is the same as without them."""
    effect = REGISTRY.get(effect_id)
    assert len(effect.starts) == 2
    with_starts = fit.make_problem(MODEL, REC)
    calls = _counting(monkeypatch)
    a = fit.fit_candidate(with_starts, (effect_id,))
    n_with = calls()
    without = fit.make_problem(MODEL, REC)
    monkeypatch.setitem(REGISTRY.effects, effect_id, dataclasses.replace(effect, starts=()))
    n0 = calls()
    b = fit.fit_candidate(without, (effect_id,))
    n_without = calls() - n0
    assert a.values == b.values
    assert n_with == n_without + len(effect.starts)
    assert a.nfev == b.nfev + len(effect.starts)


@pytest.mark.slow
def test_a_set_with_the_extra_mass_is_also_fitted_from_the_mass_s_starts(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The tuning set's viscous friction +1875 N*s/m and +75 kg: warm-started from the
    single fits, the pair stops in the local minimum near 27 kg; from the mass's own
    starts it reaches the truth."""
    from diagnosis.inputs import with_inputs
    from hil.rigmodel.evalset import TUNING

    entry = next(e for e in TUNING if e.name.startswith("viscous +1500 and extra mass"))
    rec = entry.recording(MODEL)
    prob = fit.make_problem(with_inputs(MODEL, rec), rec)
    singles = [fit.fit_candidate(prob, (i,)) for i in ("viscous_friction", "extra_mass")]
    warm = {k: dict(v) for s in singles for k, v in s.values.items()}
    ids = ("extra_mass", "viscous_friction")
    pair = fit.fit_candidate(prob, ids, warm=warm)
    assert pair.values["extra_mass"]["dM"] == pytest.approx(75.0, rel=0.05)
    assert pair.values["viscous_friction"]["dFv"] == pytest.approx(1875.0, rel=0.05)
    mass = REGISTRY.get("extra_mass")
    monkeypatch.setitem(REGISTRY.effects, "extra_mass",
                        dataclasses.replace(mass, restart_in_sets=False))
    stuck = fit.fit_candidate(prob, ids, warm=warm)
    assert stuck.values["extra_mass"]["dM"] < 40.0
    assert stuck.heldout_rms > 1.3 * pair.heldout_rms
