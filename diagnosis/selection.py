"""The selection rule: which set of candidate effects the recording supports.

The fits and their scores (``rms``: the root mean square of the weighted residuals of all
channels) come from :mod:`diagnosis.fit`.

Selection rule (named constants below):

1. every supported effect is fitted alone (least_squares, bounds, several starts where
   the effect lists them); it *pays for itself* if its held-out rms is at least
   ``MIN_GAIN_PCT`` % below the nominal model's, its training rms at least
   ``MIN_TRAIN_GAIN_PCT`` % below, and its BIC (training part, Gaussian likelihood,
   ``n ln(RSS/n) + k ln n``) at least ``MIN_BIC_DROP`` below, and the recording resolves
   it (a pure delay of at least half a sample: the effect's
   ``resolution_samples``) and its main parameter is material (at least
   ``diagnosis.fit.MATERIAL_FRACTION`` of its typical magnitude from neutral); the same
   holds for sets below;
   An effect marked ``screen_first`` (a point of entry of an unused channel: their number
   depends on the recording) is fitted alone only if its screening step from the nominal
   model (see 2.) gains at least ``SCREEN_GAIN_PCT`` % held-out; otherwise it is no
   candidate at all;
2. each of the ``TOP_BASES`` best paying effects is paired with every other supported
   effect using disjoint slots. A pair is first screened: one Gauss-Newton step in the
   added effect's parameters, the base held at its optimum (a few simulations); only a
   pair whose step gains at least ``SCREEN_GAIN_PCT`` % held-out over its base is
   fitted (warm-started from the single fits). A fitted pair is kept if
   it beats each of its members' single fits by the same margins (so an effect that
   only shows once another is modelled, like a force offset behind Coulomb friction,
   is still found); the ``TOP_BASES`` best kept pairs are extended the same way, up to
   ``max_effects``;
3. of the kept sets, those within ``TIE_BAND_PCT`` % of the best held-out rms are equally
   supported; the one with the fewest parameters, then one whose predicted responses
   agree with the recording (below), then the lowest ``rank`` sum (textbook terms before
   refinements), then the lowest BIC (the information criterion separates effects that
   the held-out part cannot, e.g. two ways to soften the accumulator's gas spring) is
   reported; the others are listed as alternatives. A model may predict channels it does
   not compare (``respond``: the rig's drive torque); a member of the band whose rms
   deviation from the recording on such a channel is more than ``RESPONSE_RATIO`` times
   the band's smallest disagrees with it. That separates sets the compared channels
   cannot: a motor speed recorded 3 % high and a pump displacement 3 % low give the
   same flow and the same pressures, but only the displacement changes the torque the
   pump takes (tuning recording: 0.014 against 0.113 N*m rms). Fewer effects first
   (before the rank) would name friction when extending only on the tuning set, but
   asymmetric friction instead of the published Coulomb friction + force offset on the
   EMPS recording: the two are equally supported on both, and both are reported;
4. if no effect pays for itself the answer is "nothing missing".
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from diagnosis.effects import REGISTRY
from diagnosis.fit import SCREEN_GAIN_PCT, CandidateFit, Problem, fit_candidate, nominal_fit, screen
from diagnosis.inputs import recorded
from diagnosis.model import compose

#: held-out gain a set must make over its reference [%]. At 2 % a clean recording from a
#: truth that is not the model (a finer step, pressure sensors of 1.5 kHz bandwidth,
#: sampling jitter) was credited with a dead volume at 3.6 % (tuning set,
#: ``hil.rigmodel.evalset.TUNING``); its smallest true single gains 8 %, which at the
#: evaluation set's 0.8 times the size is about 5 %
MIN_GAIN_PCT = 4.0
#: training-rms gain a set must make over its reference [%]. The BIC counts every sample
#: as independent, but the residuals of a truth that is not the model are correlated over
#: many samples: on the tuning set an LH_pist current offset beside the true current gain
#: lowered the training rms by 0.09 %, passed the BIC margin (13.4) and gained 15 %
#: held-out only by moving the gain, to which the held-out part is far more sensitive
#: than the training part. The smallest true set's training gain there is 8.7 %
MIN_TRAIN_GAIN_PCT = 0.5
MIN_BIC_DROP = 10.0
TIE_BAND_PCT = 2.0
TOP_BASES = 3
#: a response deviation this many times the band's smallest disagrees (rule 3); the
#: speed-gain and displacement twins of the tuning set differ by 8 and 12 times, a clean
#: recording's floor is 0.5 % of the torque's rms
RESPONSE_RATIO = 1.5
#: responses are compared as moving averages over this window [s]: where within a few
#: periods a drive's torque step lands (its current loop, the sample it falls in) is not
#: what separates the sets, a sustained deviation is
RESPONSE_WINDOW = 0.01


def _gain(new: CandidateFit, ref: CandidateFit) -> float:
    return 100.0 * (1.0 - new.heldout_rms / ref.heldout_rms) if ref.heldout_rms > 0 else 0.0


def _train_gain(new: CandidateFit, ref: CandidateFit) -> float:
    return 100.0 * (1.0 - new.train_rms / ref.train_rms) if ref.train_rms > 0 else 0.0


def pays(new: CandidateFit, ref: CandidateFit) -> bool:
    """The held-out, training and BIC margins of the selection rule, for a set whose
    parameters the recording resolves (``CandidateFit.resolved``)."""
    return (new.resolved and _gain(new, ref) >= MIN_GAIN_PCT
            and _train_gain(new, ref) >= MIN_TRAIN_GAIN_PCT
            and new.bic <= ref.bic - MIN_BIC_DROP)


_PROBLEM: Problem | None = None

Job = tuple[tuple[str, ...], Mapping[str, Mapping[str, float]] | None]


def _worker(job: tuple[Callable[..., Any], tuple[Any, ...]]) -> Any:
    assert _PROBLEM is not None
    fn, args = job
    return fn(_PROBLEM, *args)


def _cost(job: Job) -> int:
    """Rough cost of a fit: parameters times starts (the longest go first to the pool)."""
    effects = [REGISTRY.get(i) for i in job[0]]
    k = sum(len(e.params) for e in effects)
    return k * (1 + sum(len(e.starts) for e in effects if not job[1] or e.restart_in_sets))


def _map(prob: Problem, fn: Callable[..., Any], args: list[tuple[Any, ...]], workers: int,
         desc: str) -> list[Any]:
    """``fn(prob, *a)`` for each ``a``, in a process pool (``workers`` > 1) or in this
    process; results in the order of ``args``, progress on stderr."""
    global _PROBLEM
    bar = tqdm(total=len(args), desc=desc, file=sys.stderr, leave=False, mininterval=1.0)
    out: dict[int, Any] = {}
    try:
        if workers <= 1 or len(args) <= 1:
            for i, a in enumerate(args):
                out[i] = fn(prob, *a)
                bar.update()
        else:
            _PROBLEM = prob
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futs = {pool.submit(_worker, (fn, a)): i for i, a in enumerate(args)}
                for f in as_completed(futs):
                    out[futs[f]] = f.result()
                    bar.update()
    finally:
        _PROBLEM = None
        bar.close()
    return [out[i] for i in range(len(args))]


def fit_many(prob: Problem, jobs: list[Job],
             workers: int, desc: str) -> list[CandidateFit]:
    """Fit jobs (the costliest submitted first) in a process pool or in this process."""
    order = sorted(range(len(jobs)), key=lambda i: -_cost(jobs[i]))
    fits = _map(prob, fit_candidate, [jobs[i] for i in order], workers, f"fitting {desc}")
    out: list[CandidateFit | None] = [None] * len(jobs)
    for i, f in zip(order, fits, strict=True):
        out[i] = f
    return [f for f in out if f is not None]


@dataclass(frozen=True)
class Selection:
    """All fits, the chosen set, its equally supported alternatives."""

    nominal: CandidateFit
    singles: tuple[CandidateFit, ...]
    combos: tuple[CandidateFit, ...]
    chosen: CandidateFit
    alternatives: tuple[CandidateFit, ...] = field(default_factory=tuple)
    #: held-out gain [%] of the screening step of every combination considered
    screened: Mapping[tuple[str, ...], float] = field(default_factory=dict)
    #: of the equally supported sets: each response's rms deviation from the recording
    #: (:func:`response_rms`; empty without a band or a model that predicts responses)
    responses: Mapping[tuple[str, ...], Mapping[str, float]] = field(default_factory=dict)

    @property
    def nothing_missing(self) -> bool:
        return not self.chosen.ids


def _disjoint(ids: Sequence[str]) -> bool:
    seen: set[str] = set()
    for i in ids:
        s = REGISTRY.get(i).slots
        if s & seen:
            return False
        seen |= s
    return True


def select(prob: Problem, *, candidates: Sequence[str] | None = None, max_effects: int = 3,
           workers: int | None = None) -> Selection:
    """Run the selection rule of the module docstring."""
    workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    ids = list(candidates) if candidates is not None else [
        e.id for e in REGISTRY.for_model(prob.model)
        if recorded(e, prob.recording, prob.model)]
    if prob.free_nominal:
        dup = set(getattr(prob.model, "nominal_slots", ()))
        ids = [i for i in ids if not REGISTRY.get(i).slots <= dup]
    nominal = nominal_fit(prob)
    screened: dict[tuple[str, ...], float] = {}
    first = [i for i in ids if REGISTRY.get(i).screen_first]
    if first:
        gains = _map(prob, screen, [(nominal, i) for i in first], workers,
                     "screening unused channels")
        screened.update({(i,): g for i, g in zip(first, gains, strict=True)})
        ids = [i for i in ids if screened.get((i,), SCREEN_GAIN_PCT) >= SCREEN_GAIN_PCT]
    singles = fit_many(prob, [((i,), None) for i in ids], workers, "single effects")
    singles = [_with_gain(f, nominal) for f in singles]
    good = sorted((f for f in singles if pays(f, nominal)), key=lambda f: f.heldout_rms)
    by_ids: dict[tuple[str, ...], CandidateFit] = {f.ids: f for f in singles}
    kept: list[CandidateFit] = list(good)
    combos: list[CandidateFit] = []
    frontier: list[CandidateFit] = good[:TOP_BASES]
    for size in range(2, max_effects + 1):
        cands: list[tuple[tuple[str, ...], CandidateFit, str]] = []
        queued: set[tuple[str, ...]] = set()
        for base in frontier:
            for other in ids:
                new = tuple(sorted({*base.ids, other}))
                if len(new) != size or new in by_ids or new in queued or not _disjoint(new):
                    continue
                queued.add(new)
                cands.append((new, base, other))
        gains = _map(prob, screen, [(b, o) for _, b, o in cands], workers,
                     f"screening {size} effects")
        jobs: list[Job] = []
        for (new, base, other), g in zip(cands, gains, strict=True):
            screened[new] = g
            if g < SCREEN_GAIN_PCT:
                continue
            warm = {k: dict(v) for k, v in by_ids[(other,)].values.items()}
            warm.update({k: dict(v) for k, v in base.values.items()})
            jobs.append((new, warm))
        if not jobs:
            break
        fits = [_with_gain(f, nominal) for f in fit_many(prob, jobs, workers, f"{size} effects")]
        combos.extend(fits)
        by_ids.update({f.ids: f for f in fits})
        frontier = []
        for f in fits:
            subsets = [by_ids[sub] for sub in (tuple(sorted(set(f.ids) - {i})) for i in f.ids)
                       if sub in by_ids]
            if all(pays(f, sub) for sub in subsets) and any(sub in kept for sub in subsets):
                frontier.append(f)
        frontier.sort(key=lambda f: f.heldout_rms)
        kept.extend(frontier)
        frontier = frontier[:TOP_BASES]
    if not kept:
        return Selection(nominal, tuple(singles), tuple(combos), nominal, screened=screened)
    best = min(kept, key=lambda f: f.heldout_rms)
    band = [f for f in kept if f.heldout_rms <= best.heldout_rms * (1.0 + TIE_BAND_PCT / 100.0)]
    responses = {f.ids: r for f in (band if len(band) > 1 else ())
                 if (r := response_rms(prob, f.values))}
    disagrees = _disagreeing(responses)
    band.sort(key=lambda f: (f.n_params, f.ids in disagrees, f.rank, f.bic))
    return Selection(nominal, tuple(singles), tuple(combos), band[0], tuple(band[1:]),
                     screened, responses)


def response_rms(prob: Problem, values: Mapping[str, Mapping[str, float]]
                 ) -> dict[str, float]:
    """Rms deviation from the recording of each response the model predicts (its optional
    ``respond``) with the effects at ``values`` (effect id -> parameter -> value, as a
    fit's), over the whole recording as a moving average of ``RESPONSE_WINDOW``; {}
    without one."""
    respond = getattr(prob.model, "respond", None)
    if respond is None or prob.free_nominal:
        return {}
    vec = prob.with_initial(compose(prob.model, [REGISTRY.get(i) for i in values], values,
                                    dict(prob.base)))
    rec = prob.recording
    n = max(1, int(round(RESPONSE_WINDOW / rec.dt)))
    out: dict[str, float] = {}
    for ch, y in respond(vec, rec).items():
        if ch in rec.channels:
            d = np.asarray(y) - rec[ch]
            if not np.isfinite(d).all():
                out[ch] = np.inf
                continue
            d = np.convolve(d, np.full(n, 1.0 / n), mode="valid")
            out[ch] = float(np.sqrt(np.mean(d * d)))
    return out


def _disagreeing(rms: Mapping[tuple[str, ...], Mapping[str, float]]
                 ) -> set[tuple[str, ...]]:
    """The sets whose responses (set -> channel -> :func:`response_rms`) disagree with
    the recording (rule 3)."""
    if not rms:
        return set()
    out: set[tuple[str, ...]] = set()
    for ch in set.intersection(*(set(r) for r in rms.values())):
        floor = min(r[ch] for r in rms.values())
        out.update(ids for ids, r in rms.items() if r[ch] > RESPONSE_RATIO * floor)
    return out


def _with_gain(f: CandidateFit, nominal: CandidateFit) -> CandidateFit:
    return replace(f, heldout_gain_pct=_gain(f, nominal))


def marginal_gain(sel: Selection, effect_id: str) -> float:
    """Held-out gain [%] of the chosen set over the same set without ``effect_id``.

    Falls back to the gain over the nominal model when that subset was not fitted.
    """
    rest = tuple(i for i in sel.chosen.ids if i != effect_id)
    fits = {f.ids: f for f in (sel.nominal, *sel.singles, *sel.combos)}
    ref = fits.get(rest, sel.nominal)
    return _gain(sel.chosen, ref)
