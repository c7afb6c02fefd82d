"""One diagnosis run, and the scikit-learn-shaped estimator around it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from diagnosis import locate as loc
from diagnosis.effects import REGISTRY
from diagnosis.fit import HOLDOUT_FRACTION, NOMINAL, Problem, make_problem
from diagnosis.inputs import with_inputs
from diagnosis.model import Model, compose, full_vector
from diagnosis.selection import Selection, marginal_gain, select
from recordings import Recording


@dataclass(frozen=True)
class Located:
    """Where one parameter vector's simulation differs from the recording."""

    sim: Mapping[str, np.ndarray]
    residual: Mapping[str, np.ndarray]
    errors: Mapping[str, float]  # NRMSE [%], whole recording
    heldout_errors: Mapping[str, float]  # NRMSE [%], held-out part
    windows: tuple[loc.Window, ...]
    regimes: tuple[loc.RegimeRow, ...]
    unused: tuple[dict[str, float | str | bool], ...]


def locate(model: Model, vec: Mapping[str, float], rec: Recording,
           heldout: np.ndarray | None = None,
           regimes: Mapping[str, np.ndarray] | None = None) -> Located:
    """Simulate ``vec`` and locate the residual per channel, in time and by regime."""
    channels = [c for c in model.outputs if c in rec.channels]
    sim = model.simulate(vec, rec)
    res = loc.residuals(sim, rec, channels)
    regimes = regimes if regimes is not None else model.regimes(rec)
    used = set(model.inputs) | set(model.outputs) | {rec.time}
    return Located(
        sim, res, loc.errors(res, rec),
        loc.errors(res, rec, heldout) if heldout is not None else loc.errors(res, rec),
        tuple(loc.windows(res, rec)), tuple(loc.regime_table(res, rec, regimes)),
        tuple(loc.unused_channel_check(res, rec, used)),
    )


@dataclass(frozen=True)
class Diagnosis:
    """Everything a report shows."""

    model: Model
    recording: Recording
    problem: Problem
    selection: Selection
    before: Located
    after: Located
    updated: Model
    #: where the residual with the chosen effects stays above the noise
    #: (:func:`diagnosis.locate.unexplained`); empty when the library explains the recording
    unexplained: tuple[dict[str, Any], ...] = ()

    @property
    def unused_channels(self) -> list[dict[str, str | bool]]:
        """The recording's channels the model uses neither as input nor as output: name,
        unit, and whether the model computes it without comparing it (``response``: never
        a point of entry, see :mod:`diagnosis.inputs`)."""
        used = set(self.model.inputs) | set(self.model.outputs) | {self.recording.time}
        responses = set(getattr(self.model, "responses", {}) or {})
        return [{"name": n, "unit": self.recording.units[n], "response": n in responses}
                for n in self.recording.names if n not in used]

    @property
    def effects(self) -> list[dict[str, Any]]:
        """The chosen effects: id, params {name: {value, unit, stderr}}, held-out gain [%].

        ``heldout_gain_pct`` is the effect's own share: the chosen set against the same set
        without it; ``set_heldout_gain_pct`` is the whole set against the nominal model.
        """
        ch = self.selection.chosen
        out = []
        for eid in ch.ids:
            eff = REGISTRY.get(eid)
            out.append({
                "id": eid, "title": eff.title,
                "params": {p.name: {"value": ch.values[eid][p.name], "unit": p.unit,
                                    "stderr": ch.stderr[eid][p.name]} for p in eff.params},
                "heldout_gain_pct": marginal_gain(self.selection, eid),
                "set_heldout_gain_pct": ch.heldout_gain_pct,
            })
        return out


def diagnose(model: Model, rec: Recording, *, holdout: float = HOLDOUT_FRACTION,
             max_effects: int = 3, workers: int | None = None,
             candidates: Sequence[str] | None = None, calibrate: bool = False) -> Diagnosis:
    """Locate, explain, fit and select, then locate again with the chosen effects.

    With ``calibrate`` the model's own parameters are fitted on the training part, for
    the nominal model and again together with every candidate (see
    :func:`diagnosis.fit.make_problem`); "before" is then the nominal model at its best.
    """
    model = with_inputs(model, rec)
    prob = make_problem(model, rec, holdout, free_nominal=calibrate)
    regimes = model.regimes(rec)
    before = locate(model, prob.with_initial(prob.base), rec, prob.heldout, regimes)
    sel = select(prob, candidates=candidates, max_effects=max_effects, workers=workers)
    ids = sel.chosen.ids
    values = {k: v for k, v in sel.chosen.values.items() if k != NOMINAL}
    nominal = sel.chosen.values.get(NOMINAL)
    base = dict(prob.base)
    if nominal:
        base.update(nominal)
        model = model.with_params(nominal)
    vec = compose(model, [REGISTRY.get(i) for i in ids], values, base)
    after = locate(model, prob.with_initial(vec), rec, prob.heldout, regimes)
    updated = model.with_effects(values) if ids else model
    left = tuple(loc.unexplained(after.residual, rec, regimes))
    return Diagnosis(model, rec, prob, sel, before, after, updated, left)


class Diagnoser:
    """``fit`` a recording, then ``predict``/``score`` others with the updated model."""

    def __init__(self, model: Model, *, holdout: float = HOLDOUT_FRACTION,
                 max_effects: int = 3, workers: int | None = None,
                 candidates: Sequence[str] | None = None, calibrate: bool = False) -> None:
        self.model = model
        self.calibrate = calibrate
        self.holdout = holdout
        self.max_effects = max_effects
        self.workers = workers
        self.candidates = candidates

    def fit(self, rec: Recording) -> Diagnoser:
        """Diagnose ``rec``; sets ``diagnosis_`` and ``model_`` (the updated model)."""
        self.diagnosis_ = diagnose(self.model, rec, holdout=self.holdout,
                                   max_effects=self.max_effects, workers=self.workers,
                                   candidates=self.candidates, calibrate=self.calibrate)
        self.model_ = self.diagnosis_.updated
        return self

    def predict(self, rec: Recording) -> dict[str, np.ndarray]:
        """Output channels of the updated model on ``rec``."""
        return self.model_.simulate(full_vector(self.model_), rec)

    def score(self, rec: Recording) -> float:
        """Mean over output channels of 1 - (NRMSE/100)^2 (1 is a perfect fit)."""
        sim = self.predict(rec)
        chans = [c for c in self.model_.outputs if c in rec.channels]
        errs = loc.errors(loc.residuals(sim, rec, chans), rec)
        return float(np.mean([1.0 - (e / 100.0) ** 2 for e in errs.values()]))
