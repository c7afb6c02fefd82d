"""Fit one set of candidate effects on a training part and score it on a held-out part.

The selection among the fits is :mod:`diagnosis.selection`.

Scoring. Each output channel's residual is weighted by 1 / (rms of the nominal model's
residual of that channel on the training part), so that every channel starts with equal
weight. ``rms`` below is the root mean square of the weighted residuals of all channels.

A combination is first screened (:func:`screen`): one Gauss-Newton step in the added
effect's parameters, the rest held at their optimum; only one that gains is fitted.

Standard errors come from the Jacobian at the optimum, ``s^2 (J^T J)^-1``; residuals
are correlated in time, so they are lower bounds.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from scipy.optimize import least_squares

from diagnosis.effects import REGISTRY
from diagnosis.model import Effect, Model, Param, compose, full_vector, supports
from eha_ctrl.errors import ParamError, RecordingError
from recordings import Recording

HOLDOUT_FRACTION = 0.3
#: starts are moved this fraction of the parameter's typical magnitude inside the bounds [-]
START_INSET = 1e-2
#: key of the model's own parameters in CandidateFit.values when they are fitted too
NOMINAL = "nominal"
#: relative tolerance on cost and step of each least-squares fit [-]: a cost change below
#: 1e-4 of the cost is far inside the selection's margins (``diagnosis.selection``: 4 %
#: held-out, a BIC drop of 10) and a step below 1e-4 of a parameter far inside its
#: standard error; tighter, the trust region only shrinks for several more replays
FIT_TOL = 1e-4
#: a combination is fitted only if its screening step gains this much held-out [%]
SCREEN_GAIN_PCT = 0.5
#: relative finite-difference step of the screen for models that do not set ``fd_step``
SCREEN_FD_STEP = 1e-3
#: most cost evaluations per start (the finite-difference Jacobian comes on top)
MAX_NFEV = 60
#: training residuals a problem remembers (:meth:`Problem.train_residual`)
MEMO_SIZE = 16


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
    #: initial-state nuisances (see :func:`make_problem`): slot names, and per channel
    #: the outputs' sensitivity to each, one column per slot (unweighted) [unit/unit]
    initial: tuple[str, ...] = ()
    sensitivity: Mapping[str, np.ndarray] = field(default_factory=dict)

    def _residuals(self, sim: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray],
                                                                  np.ndarray]:
        """Weighted residual per channel with the initial-state nuisances removed, and
        their least-squares values on the training part. ``sim`` is a replay of the whole
        recording or of its first samples (at least the training part,
        :attr:`train_recording`); the residual is as long."""
        n = len(sim[self.channels[0]])
        if n < self.recording.n and self.train[n:].any():
            raise ValueError(f"expected a replay of at least the training part, but got "
                             f"{n} of {self.recording.n} samples")
        train = self.train[:n]
        r = {c: (sim[c] - self.recording[c][:n]) * self.weights[c] for c in self.channels}
        if not self.initial:
            return r, np.zeros(0)
        a = np.concatenate([self.sensitivity[c][:n][train] * self.weights[c]
                            for c in self.channels])
        b = np.concatenate([r[c][train] for c in self.channels])
        if not np.isfinite(b).all():
            return r, np.zeros(len(self.initial))
        coef = np.linalg.lstsq(a, b, rcond=None)[0]
        return {c: r[c] - (self.sensitivity[c][:n] @ coef) * self.weights[c]
                for c in self.channels}, coef

    def weighted(self, sim: Mapping[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
        """Weighted residuals of all channels over ``mask``, concatenated (initial-state
        nuisances removed, fitted on the training part)."""
        r, _ = self._residuals(sim)
        n = len(r[self.channels[0]])
        if mask[n:].any():
            raise ValueError(f"expected a replay of every masked sample, but got {n} of "
                             f"{mask.size} samples")
        return np.concatenate([r[c][mask[:n]] for c in self.channels])

    @cached_property
    def train_recording(self) -> Recording:
        """What a training residual needs replayed: the training part and the model's
        ``lookahead`` (how far past a sample [s] its replay reads the recorded inputs, an
        optional attribute of the model), or the whole recording if it declares none.

        A replay's sample depends on no input later than the lookahead, so the training
        residual is the same as from a replay of the whole recording, at the training share
        (1 - holdout) of the cost: the fits' residuals and Jacobian columns are most of the
        diagnosis's time. Cut once per problem, for all its fits and screens.
        """
        rec = self.recording
        la = getattr(self.model, "lookahead", None)
        if la is None:
            return rec
        last = int(np.flatnonzero(self.train)[-1]) + 1 if self.train.any() else 0
        stop = min(rec.n, last + int(np.ceil(float(la) / rec.dt)) + 1)
        return rec if stop >= rec.n else rec.slice(0, stop)

    @cached_property
    def _memo(self) -> OrderedDict[tuple[tuple[str, float], ...], np.ndarray]:
        return OrderedDict()

    def train_residual(self, vec: Mapping[str, float]) -> np.ndarray:
        """The weighted training residual (non-finite entries replaced) of the model at the
        parameter vector ``vec``, replayed on :attr:`train_recording`.

        Remembered for the last :data:`MEMO_SIZE` vectors: a replay is a pure function of
        the vector, and the same vector comes back (the nominal model at the first point
        of each single fit; a base at its optimum, with the added effect at its neutral
        value, at the first point of each of its screens).
        """
        key = tuple(sorted(vec.items()))
        got = self._memo.get(key)
        if got is None:
            got = _finite(self.weighted(self.model.simulate(vec, self.train_recording),
                                        self.train))
            self._memo[key] = got
            if len(self._memo) > MEMO_SIZE:
                self._memo.popitem(last=False)
        else:
            self._memo.move_to_end(key)
        return got.copy()

    def with_initial(self, vec: Mapping[str, float]) -> dict[str, float]:
        """``vec`` with its initial-state slots at their fitted values (one simulation)."""
        out = dict(vec)
        if self.initial:
            _, coef = self._residuals(self.model.simulate(out, self.recording))
            for slot, c in zip(self.initial, coef, strict=True):
                out[slot] += float(c)
        return out


#: a finding's main parameter must differ from its neutral value by at least this share
#: of the parameter's typical magnitude (``Param.typical``)
MATERIAL_FRACTION = 0.05


def material(effect: Effect, value: float) -> bool:
    """Whether ``value`` of the effect's main parameter is a finding worth the name.

    A fit can move a sensitive data-sheet value by a few parts per million to soak up
    what differs between any truth and a discretised model (a finer step, sensor
    bandwidth): on a clean acquired recording the pump displacement "paid" at
    -0.0033 % (a third of a thousandth of its typical 1 %), significant against its
    standard error and worth 2 % held-out, yet below any catalogue tolerance. A claim
    needs its main parameter at least MATERIAL_FRACTION of the typical magnitude away
    from neutral; the smallest true effect of the evaluation set is 0.2 of it (pump
    leakage 2e-12 of 1e-11 m^3/(s*Pa)).
    """
    p = next(q for q in effect.params if q.name == effect.main)
    return abs(value - p.value) >= MATERIAL_FRACTION * p.typical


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
    #: every member's main parameter at or above its effect's resolution floor and
    #: material (:func:`material`)
    resolved: bool = True
    #: held-out rms of each channel's weighted residual, by channel
    heldout_channels: Mapping[str, float] = field(default_factory=dict)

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
    weights = _weights(sim, rec, channels, train)
    initial = dict(getattr(model, "initial_slots", {}))
    sens = _sensitivity(model, rec, base, sim, initial, channels)
    prob = Problem(model, rec, channels, train, ~train, weights, base, free_nominal,
                   tuple(initial), sens)
    if initial:
        # weigh by the residual with the initial states at their best
        weights = _weights(model.simulate(prob.with_initial(base), rec), rec, channels, train)
        prob = replace(prob, weights=weights)
    if free_nominal:
        # reweight with the residual of the calibrated nominal model
        nom = fit_candidate(prob, ())
        vec = dict(base)
        vec.update(nom.values[NOMINAL])
        weights = _weights(model.simulate(prob.with_initial(vec), rec), rec, channels, train)
        prob = replace(prob, weights=weights, base=vec)
    return prob


def _sensitivity(model: Model, rec: Recording, base: Mapping[str, float],
                 sim: Mapping[str, np.ndarray], steps: Mapping[str, float],
                 channels: Sequence[str]) -> dict[str, np.ndarray]:
    """d(output)/d(slot) at ``base`` by one forward difference per slot of ``steps``:
    per channel an (n, len(steps)) array."""
    cols: dict[str, list[np.ndarray]] = {c: [] for c in channels}
    for slot, h in steps.items():
        v = dict(base)
        v[slot] += h
        up = model.simulate(v, rec)
        for c in channels:
            cols[c].append((up[c] - sim[c]) / h)
    return {c: np.column_stack(cols[c]) for c in channels} if steps else {}


def _weights(sim: Mapping[str, np.ndarray], rec: Recording, channels: Sequence[str],
             train: np.ndarray) -> dict[str, float]:
    """1 / (rms of the residual over ``train``) per channel (floored by the channel's spread)."""
    weights = {}
    for c in channels:
        rms = float(np.sqrt(np.mean((sim[c][train] - rec[c][train]) ** 2)))
        weights[c] = 1.0 / max(rms, 1e-12 * (float(np.std(rec[c])) or 1.0))
    return weights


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

    def vector(x: np.ndarray) -> dict[str, float]:
        vals = _values(layout, x)
        base = dict(prob.base)
        base.update(vals.pop(NOMINAL, {}))
        return compose(prob.model, effects, vals, base)

    def simulate(x: np.ndarray) -> dict[str, np.ndarray]:
        return prob.model.simulate(vector(x), prob.recording)

    def resid(x: np.ndarray) -> np.ndarray:
        return prob.train_residual(vector(x))

    return _Setup(effects, layout, np.array([q.lo for q in specs]),
                  np.array([q.hi for q in specs]), x_base, sc, simulate, resid)


def _finite(r: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(r), r, 1e6)


def fit_candidate(prob: Problem, ids: Sequence[str],
                  warm: Mapping[str, Mapping[str, float]] | None = None) -> CandidateFit:
    """Fit the effects ``ids`` jointly on the training part; score on the held-out part.

    With ``prob.free_nominal`` the model's own parameters are fitted alongside (their
    values are reported under the key :data:`NOMINAL`). Warm-started fits use the warm
    start only; cold fits also use each effect's extra ``starts``, each one that begins
    with a training cost below the best optimum found so far (a start on the far side of
    a local minimum of a delay or a lag; one that begins above it is not fitted). An
    effect marked ``restart_in_sets`` has its extra starts fitted in a warm-started set
    too, the other parameters at the warm start, whatever cost they begin at.
    """
    su = _setup(prob, ids, warm)
    effects, layout, lo, hi, x_base = su.effects, su.layout, su.lo, su.hi, su.x_base
    simulate, resid, sc = su.simulate, su.resid, su.scale
    starts = [(x_base, False)]  # (start, fitted whatever cost it begins at)
    for e in effects:
        if warm and not e.restart_in_sets:
            continue
        for st in e.starts:
            x = x_base.copy()
            for j, (i, p) in enumerate(layout):
                if i == e.id and p in st:
                    x[j] = st[p]
            starts.append((x, bool(warm)))

    if not layout:
        sim = simulate(x_base)
        tr = prob.weighted(sim, prob.train)
        ho = prob.weighted(sim, prob.heldout)
        bic, aic = _info(float(np.sum(tr**2)), tr.size, 0)
        return CandidateFit((), {}, {}, float(np.sqrt(np.mean(tr**2))),
                            float(np.sqrt(np.mean(ho**2))), bic, aic, 0, 1, True,
                            heldout_channels=_per_channel(prob, ho))
    # start strictly inside the bounds: a start on a bound may stall the trust region
    inset = np.minimum(START_INSET * sc, 0.25 * (hi - lo))
    best = None
    nfev = 0
    fd_step = getattr(prob.model, "fd_step", None)
    for x0, always in starts:
        x0 = np.clip(x0, lo + inset, hi - inset)
        if best is not None and not always:
            # an extra start is pursued only if it begins below the best optimum found so
            # far: one replay (remembered for the fit's first step) instead of a fit
            nfev += 1
            if 0.5 * float(np.sum(resid(x0) ** 2)) >= best.cost:
                continue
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
    vals = _values(layout, x_best)
    dt = prob.recording.dt
    resolved = all(abs(vals[e.id][e.main]) >= e.resolution_samples * dt
                   and material(e, vals[e.id][e.main]) for e in effects)
    return CandidateFit(tuple(ids), vals, _values(layout, se),
                        float(np.sqrt(rss / m)), float(np.sqrt(np.mean(ho**2))), bic, aic, k,
                        nfev, bool(best.success), str(best.message), resolved=resolved,
                        heldout_channels=_per_channel(prob, ho))


def _per_channel(prob: Problem, ho: np.ndarray) -> dict[str, float]:
    """rms per channel of a held-out residual as :meth:`Problem.weighted` concatenates it."""
    parts = np.split(_finite(ho), len(prob.channels))
    return {c: float(np.sqrt(np.mean(r**2))) for c, r in zip(prob.channels, parts, strict=True)}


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
