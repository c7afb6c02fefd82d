"""Fit candidate effects on a training part, select on a held-out part.

Scoring. Each output channel's residual is weighted by 1 / (rms of the nominal model's
residual of that channel on the training part), so that every channel starts with equal
weight. ``rms`` below is the root mean square of the weighted residuals of all channels.

Selection rule (named constants below):

1. every supported effect is fitted alone (least_squares, bounds, several starts where
   the effect lists them); it *pays for itself* if its held-out rms is at least
   ``MIN_GAIN_PCT`` % below the nominal model's and its BIC (training part, Gaussian
   likelihood, ``n ln(RSS/n) + k ln n``) is at least ``MIN_BIC_DROP`` below;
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
   supported; the one with the fewest parameters, then the lowest ``rank`` sum (textbook
   terms before refinements), then the lowest BIC (the information criterion separates
   effects that the held-out part cannot, e.g. two ways to soften the accumulator's gas
   spring) is reported; the others are
   listed as alternatives;
4. if no effect pays for itself the answer is "nothing missing".

Standard errors come from the Jacobian at the optimum, ``s^2 (J^T J)^-1``; residuals
are correlated in time, so they are lower bounds.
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
from scipy.optimize import least_squares
from tqdm import tqdm

from diagnosis.effects import REGISTRY
from diagnosis.model import Effect, Model, Param, compose, full_vector, supports
from eha_ctrl.errors import ParamError, RecordingError
from recordings import Recording

MIN_GAIN_PCT = 2.0
MIN_BIC_DROP = 10.0
TIE_BAND_PCT = 2.0
TOP_BASES = 3
HOLDOUT_FRACTION = 0.3
#: starts are moved this fraction of the parameter's typical magnitude inside the bounds [-]
START_INSET = 1e-2
#: key of the model's own parameters in CandidateFit.values when they are fitted too
NOMINAL = "nominal"
#: relative tolerance on cost and step of each least-squares fit [-]
FIT_TOL = 1e-6
#: a combination is fitted only if its screening step gains this much held-out [%]
SCREEN_GAIN_PCT = 0.5
#: relative finite-difference step of the screen for models that do not set ``fd_step``
SCREEN_FD_STEP = 1e-3
#: most cost evaluations per start (the finite-difference Jacobian comes on top)
MAX_NFEV = 60


@dataclass(frozen=True)
class Problem:
    """A model, a recording and how it is split and weighted."""

    model: Model
    recording: Recording
    channels: tuple[str, ...]
    train: np.ndarray  # bool mask
    heldout: np.ndarray  # bool mask
    weights: Mapping[str, float]
    base: Mapping[str, float]
    #: fit the model's own parameters together with every candidate
    free_nominal: bool = False

    def weighted(self, sim: Mapping[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
        """Weighted residuals of all channels over ``mask``, concatenated."""
        return np.concatenate([(sim[c][mask] - self.recording[c][mask]) * self.weights[c]
                               for c in self.channels])


@dataclass(frozen=True)
class CandidateFit:
    """The fit of one set of effects (``ids == ()`` is the nominal model)."""

    ids: tuple[str, ...]
    values: Mapping[str, Mapping[str, float]]
    stderr: Mapping[str, Mapping[str, float]]
    train_rms: float
    heldout_rms: float
    bic: float
    aic: float
    n_params: int
    nfev: int
    success: bool
    message: str = ""
    heldout_gain_pct: float = 0.0

    @property
    def rank(self) -> int:
        return sum(REGISTRY.get(i).rank for i in self.ids)


def make_problem(model: Model, rec: Recording, holdout: float = HOLDOUT_FRACTION,
                 free_nominal: bool = False) -> Problem:
    """Split (first part training, last ``holdout`` fraction held out) and weight.

    With ``free_nominal`` the nominal model's parameters are fitted with every candidate
    (they are nuisance parameters); the weights then come from the nominal model at its
    best fit, and effects that only duplicate a nominal parameter are not candidates.
    """
    if not 0.05 <= holdout <= 0.8:
        raise ParamError(f"holdout fraction: expected 0.05 <= value <= 0.8, but got {holdout}")
    channels = tuple(c for c in model.outputs if c in rec.channels)
    if not channels:
        raise ParamError(f"{rec.source}: expected some of the model outputs "
                         f"{sorted(model.outputs)}, but got {sorted(rec.names)}")
    rec.require({c: model.outputs[c] for c in channels})
    n = rec.n
    cut = int(round((1.0 - holdout) * n))
    train = np.zeros(n, dtype=bool)
    train[:cut] = True
    base = full_vector(model)
    sim = model.simulate(base, rec)
    bad = [c for c in channels if not np.isfinite(sim[c]).all()]
    if bad:
        raise RecordingError(f"{rec.source}: expected model '{model.name}' to replay the "
                             f"recording, but its prediction of {bad} is not finite")
    weights = {}
    for c in channels:
        rms = float(np.sqrt(np.mean((sim[c][train] - rec[c][train]) ** 2)))
        weights[c] = 1.0 / max(rms, 1e-12 * (float(np.std(rec[c])) or 1.0))
    prob = Problem(model, rec, channels, train, ~train, weights, base, free_nominal)
    if free_nominal:
        # reweight with the residual of the calibrated nominal model
        nom = fit_candidate(prob, ())
        vec = dict(base)
        vec.update(nom.values[NOMINAL])
        sim = model.simulate(vec, rec)
        for c in channels:
            rms = float(np.sqrt(np.mean((sim[c][train] - rec[c][train]) ** 2)))
            weights[c] = 1.0 / max(rms, 1e-12 * (float(np.std(rec[c])) or 1.0))
        prob = Problem(model, rec, channels, train, ~train, weights, vec, free_nominal)
    return prob


def _layout(effects: Sequence[Effect]) -> list[tuple[str, str]]:
    return [(e.id, p.name) for e in effects for p in e.params]


def _values(layout: list[tuple[str, str]], x: np.ndarray) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for (eid, pname), v in zip(layout, x, strict=True):
        out.setdefault(eid, {})[pname] = float(v)
    return out


def _info(rss: float, m: int, k: int) -> tuple[float, float]:
    ll = m * np.log(max(rss, 1e-300) / m)
    return float(ll + k * np.log(m)), float(ll + 2 * k)


def _spec(prob: Problem, eid: str, pname: str) -> Param:
    if eid == NOMINAL:
        return next(p for p in prob.model.params if p.name == pname)
    return REGISTRY.get(eid).param(pname)


@dataclass(frozen=True)
class _Setup:
    """The parameter layout of one set of effects and its residual functions."""

    effects: list[Effect]
    layout: list[tuple[str, str]]
    lo: np.ndarray
    hi: np.ndarray
    x_base: np.ndarray
    #: typical magnitude per parameter: the fit runs in u = x / scale
    scale: np.ndarray
    simulate: Callable[[np.ndarray], dict[str, np.ndarray]]
    resid: Callable[[np.ndarray], np.ndarray]


def _setup(prob: Problem, ids: Sequence[str],
           warm: Mapping[str, Mapping[str, float]] | None) -> _Setup:
    effects = [REGISTRY.get(i) for i in ids]
    for e in effects:
        if not supports(prob.model, e):
            raise ParamError(f"model '{prob.model.name}': expected a supported effect, "
                             f"but got '{e.id}'")
    layout = _layout(effects)
    if prob.free_nominal:
        layout += [(NOMINAL, p.name) for p in prob.model.params]
    specs = [_spec(prob, i, p) for i, p in layout]
    x_base = np.array([prob.base[p] if i == NOMINAL else q.value
                       for (i, p), q in zip(layout, specs, strict=True)])
    if warm:
        for j, (i, p) in enumerate(layout):
            if i in warm and p in warm[i]:
                x_base[j] = warm[i][p]
    # one finite-difference step and one trust region then suit parameters of any unit
    sc = np.array([q.typical if i != NOMINAL else (abs(x) or q.typical)
                   for (i, _), q, x in zip(layout, specs, x_base, strict=True)])

    def simulate(x: np.ndarray) -> dict[str, np.ndarray]:
        vals = _values(layout, x)
        base = dict(prob.base)
        base.update(vals.pop(NOMINAL, {}))
        vec = compose(prob.model, effects, vals, base)
        return prob.model.simulate(vec, prob.recording)

    def resid(x: np.ndarray) -> np.ndarray:
        return _finite(prob.weighted(simulate(x), prob.train))

    return _Setup(effects, layout, np.array([q.lo for q in specs]),
                  np.array([q.hi for q in specs]), x_base, sc, simulate, resid)


def _finite(r: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(r), r, 1e6)


def fit_candidate(prob: Problem, ids: Sequence[str],
                  warm: Mapping[str, Mapping[str, float]] | None = None) -> CandidateFit:
    """Fit the effects ``ids`` jointly on the training part; score on the held-out part.

    With ``prob.free_nominal`` the model's own parameters are fitted alongside (their
    values are reported under the key :data:`NOMINAL`). Warm-started fits use the warm
    start only; cold fits also use each effect's extra ``starts``.
    """
    su = _setup(prob, ids, warm)
    effects, layout, lo, hi, x_base = su.effects, su.layout, su.lo, su.hi, su.x_base
    simulate, resid, sc = su.simulate, su.resid, su.scale
    starts = [x_base]
    for e in effects if not warm else []:
        for st in e.starts:
            x = x_base.copy()
            for j, (i, p) in enumerate(layout):
                if i == e.id and p in st:
                    x[j] = st[p]
            starts.append(x)

    if not layout:
        sim = simulate(x_base)
        tr = prob.weighted(sim, prob.train)
        ho = prob.weighted(sim, prob.heldout)
        bic, aic = _info(float(np.sum(tr**2)), tr.size, 0)
        return CandidateFit((), {}, {}, float(np.sqrt(np.mean(tr**2))),
                            float(np.sqrt(np.mean(ho**2))), bic, aic, 0, 1, True)
    # start strictly inside the bounds: a start on a bound may stall the trust region
    inset = np.minimum(START_INSET * sc, 0.25 * (hi - lo))
    best = None
    nfev = 0
    fd_step = getattr(prob.model, "fd_step", None)
    for x0 in starts:
        x0 = np.clip(x0, lo + inset, hi - inset)
        fun, jac = _scaled(resid, sc, hi / sc, fd_step)
        r = least_squares(fun, x0 / sc, jac=jac, bounds=(lo / sc, hi / sc),
                          x_scale="jac", method="trf", ftol=FIT_TOL, xtol=FIT_TOL,
                          max_nfev=MAX_NFEV)
        nfev += r.nfev
        if best is None or r.cost < best.cost:
            best = r
    assert best is not None
    x_best = best.x * sc
    m = best.fun.size
    k = len(layout)
    rss = float(2.0 * best.cost)
    J = best.jac
    s2 = rss / max(m - k, 1)
    cov = np.linalg.pinv(J.T @ J) * s2
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * sc
    ho = prob.weighted(simulate(x_best), prob.heldout)
    bic, aic = _info(rss, m, k)
    return CandidateFit(tuple(ids), _values(layout, x_best), _values(layout, se),
                        float(np.sqrt(rss / m)), float(np.sqrt(np.mean(ho**2))), bic, aic, k,
                        nfev, bool(best.success), str(best.message))


def _scaled(resid: Callable[[np.ndarray], np.ndarray], sc: np.ndarray, u_hi: np.ndarray,
            fd_step: float | None) -> tuple[Callable[[np.ndarray], np.ndarray],
                                            Callable[[np.ndarray], np.ndarray] | str]:
    """Residuals of the scaled parameters u = x / sc and their Jacobian.

    Without ``fd_step`` the Jacobian is scipy's 2-point estimate. With it, each column is
    a forward difference of step ``fd_step * max(|u|, 1)`` (backward at the upper
    bound): a model whose outputs are smooth in its parameters only above a tolerance
    needs a step that does not shrink to round-off where a parameter starts at 0.
    """
    last: dict[str, np.ndarray] = {}

    def fun(u: np.ndarray) -> np.ndarray:
        r = resid(u * sc)
        last["u"], last["r"] = u.copy(), r
        return r

    if fd_step is None:
        return fun, "2-point"
    step = float(fd_step)

    def jac(u: np.ndarray) -> np.ndarray:
        r0 = last["r"] if "u" in last and np.array_equal(last["u"], u) else resid(u * sc)
        out = np.empty((r0.size, u.size))
        for j in range(u.size):
            out[:, j] = _fd_column(lambda v: resid(v * sc), u, j, step, u_hi, r0)
        return out

    return fun, jac


def _fd_column(resid: Callable[[np.ndarray], np.ndarray], u: np.ndarray, j: int,
               step: float, u_hi: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Column ``j`` of the Jacobian of ``resid`` at ``u`` (where it is ``r0``): a forward
    difference of step ``step * max(|u_j|, 1)``, backward where that would pass ``u_hi``."""
    h = step * max(abs(float(u[j])), 1.0)
    if u[j] + h > u_hi[j]:
        h = -h
    up = u.copy()
    up[j] += h
    return (resid(up) - r0) / h


def screen(prob: Problem, base: CandidateFit, other: str) -> float:
    """Held-out gain [%] over ``base`` of one Gauss-Newton step in the parameters of
    ``other`` alone, ``base`` held at its optimum (full step or, if that loses, a third
    of it): a few simulations instead of a fit. A combination whose added effect cannot
    gain even ``SCREEN_GAIN_PCT`` % this way is not fitted (the fit would only refine
    what the step found; a gain it finds is at least the step's, up to the held-out
    noise of the step).
    """
    ids = tuple(sorted({*base.ids, other}))
    su = _setup(prob, ids, base.values)
    cols = [j for j, (i, _) in enumerate(su.layout) if i == other]
    sc, lo, hi = su.scale, su.lo / su.scale, su.hi / su.scale
    inset = np.minimum(START_INSET, 0.25 * (hi - lo))
    u0 = su.x_base / sc
    u0[cols] = np.clip(u0[cols], lo[cols] + inset[cols], hi[cols] - inset[cols])
    r0 = su.resid(u0 * sc)
    step = float(getattr(prob.model, "fd_step", None) or SCREEN_FD_STEP)
    J = np.empty((r0.size, len(cols)))
    for n, j in enumerate(cols):
        J[:, n] = _fd_column(lambda v: su.resid(v * sc), u0, j, step, hi, r0)
    du = np.linalg.lstsq(J, -r0, rcond=None)[0]
    best = -np.inf
    for frac in (1.0, 1.0 / 3.0):
        u = u0.copy()
        u[cols] = np.clip(u0[cols] + frac * du, lo[cols], hi[cols])
        ho = prob.weighted(su.simulate(u * sc), prob.heldout)
        rms = float(np.sqrt(np.mean(_finite(ho) ** 2)))
        gain = 100.0 * (1.0 - rms / base.heldout_rms) if base.heldout_rms > 0 else 0.0
        best = max(best, gain)
        if gain >= SCREEN_GAIN_PCT:
            break
    return best


def nominal_fit(prob: Problem) -> CandidateFit:
    """The nominal model scored like a candidate (its parameters fitted if free)."""
    return fit_candidate(prob, ())


def _gain(new: CandidateFit, ref: CandidateFit) -> float:
    return 100.0 * (1.0 - new.heldout_rms / ref.heldout_rms) if ref.heldout_rms > 0 else 0.0


def pays(new: CandidateFit, ref: CandidateFit) -> bool:
    """The held-out and BIC margins of the selection rule."""
    return _gain(new, ref) >= MIN_GAIN_PCT and new.bic <= ref.bic - MIN_BIC_DROP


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
    return k * (1 + (0 if job[1] else sum(len(e.starts) for e in effects)))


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
        e.id for e in REGISTRY.for_model(prob.model)]
    if prob.free_nominal:
        dup = set(getattr(prob.model, "nominal_slots", ()))
        ids = [i for i in ids if not REGISTRY.get(i).slots <= dup]
    nominal = nominal_fit(prob)
    singles = fit_many(prob, [((i,), None) for i in ids], workers, "single effects")
    singles = [_with_gain(f, nominal) for f in singles]
    good = sorted((f for f in singles if pays(f, nominal)), key=lambda f: f.heldout_rms)
    by_ids: dict[tuple[str, ...], CandidateFit] = {f.ids: f for f in singles}
    kept: list[CandidateFit] = list(good)
    combos: list[CandidateFit] = []
    frontier: list[CandidateFit] = good[:TOP_BASES]
    screened: dict[tuple[str, ...], float] = {}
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
    band.sort(key=lambda f: (f.n_params, f.rank, f.bic))
    return Selection(nominal, tuple(singles), tuple(combos), band[0], tuple(band[1:]),
                     screened)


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
