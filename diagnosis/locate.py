"""Where do simulation and recording differ: per channel, in time, by regime.

NRMSE [%] of a channel is ``100 * rms(sim - meas) / std(meas)`` over the samples scored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate, correlation_lags
from scipy.stats import median_abs_deviation

from recordings import Recording

#: a window is this fraction of the recording's duration [-]
WINDOW_FRACTION = 0.02
#: |correlation| above which an unused channel is reported as lining up [-]
CORRELATION_FLAG = 0.3
#: the lags over which an unused channel is correlated with a residual: +-this [s]
MAX_LAG_S = 0.5
#: an event of an unused channel (an edge or a step) is a sample-to-sample change larger
#: than this many robust standard deviations of its changes [-]
EVENT_SIGMAS = 8.0
#: the residual energy locked to an event is counted over +-this around it [s]
EVENT_HALF_WIDTH_S = 0.1
#: residual energy share over time share around an unused channel's events above which
#: the channel is reported as lining up (when the events cover at most half the time) [-]
EVENT_FLAG = 3.0

#: the residual is smoothed by a moving mean over this duration before the noise test [s]
SMOOTH_S = 0.02
#: a window is left unexplained where the smoothed residual's rms is above this many
#: times what white noise at the channel's noise floor leaves after the same smoothing
NOISE_FACTOR = 5.0
#: ... and above this share of the channel's standard deviation (a residual smaller than
#: that is of no consequence for the model's use, whatever the sensor's resolution) [%]
MATERIAL_PCT = 1.0


@dataclass(frozen=True)
class Window:
    """A stretch of time holding ``share_pct`` [%] of a channel's residual energy."""

    start_s: float
    end_s: float
    channel: str
    share_pct: float


@dataclass(frozen=True)
class RegimeRow:
    """Residual statistics of one channel in one regime."""

    regime: str
    channel: str
    samples_pct: float
    nrmse_pct: float
    energy_pct: float

    @property
    def concentration(self) -> float:
        """Energy share over sample share: > 1 means the residual gathers in this regime."""
        return self.energy_pct / self.samples_pct if self.samples_pct > 0 else 0.0


def residuals(sim: Mapping[str, np.ndarray], rec: Recording,
              channels: list[str]) -> dict[str, np.ndarray]:
    """sim - measured, per channel [channel unit]."""
    return {c: np.asarray(sim[c]) - rec[c] for c in channels}


def nrmse(res: np.ndarray, meas: np.ndarray) -> float:
    """100 * rms(res) / std(meas) [%]."""
    scale = float(np.std(meas)) or 1.0
    return float(100.0 * np.sqrt(np.mean(res**2)) / scale)


def errors(res: Mapping[str, np.ndarray], rec: Recording, mask: np.ndarray | None = None
           ) -> dict[str, float]:
    """NRMSE [%] per channel, over ``mask`` if given (scale: std over the whole recording)."""
    out = {}
    for c, r in res.items():
        m = slice(None) if mask is None else mask
        out[c] = float(100.0 * np.sqrt(np.mean(r[m] ** 2)) / (float(np.std(rec[c])) or 1.0))
    return out


def _window_edges(n: int) -> tuple[int, np.ndarray]:
    """(window length, first sample of every window) for ``n`` samples."""
    w = max(10, int(round(WINDOW_FRACTION * n)))
    return w, np.arange(0, n, w)


def windows(res: Mapping[str, np.ndarray], rec: Recording, top: int = 10) -> list[Window]:
    """The windows holding most residual energy, largest share first (all channels)."""
    n = rec.n
    w, edges = _window_edges(n)
    t = rec.t
    out = []
    for c, r in res.items():
        e = r.astype(float) ** 2
        total = float(e.sum()) or 1.0
        sums = np.add.reduceat(e, edges)
        for i, s in zip(edges.tolist(), sums, strict=True):
            j = min(i + w, n) - 1
            out.append(Window(float(t[i]), float(t[j]), c, float(100.0 * s / total)))
    out.sort(key=lambda x: -x.share_pct)
    return out[:top]


def regime_table(res: Mapping[str, np.ndarray], rec: Recording,
                 regimes: Mapping[str, np.ndarray]) -> list[RegimeRow]:
    """One row per (regime, channel)."""
    rows = []
    for c, r in res.items():
        e = r.astype(float) ** 2
        total = float(e.sum()) or 1.0
        scale = float(np.std(rec[c])) or 1.0
        for name, mask in regimes.items():
            k = int(mask.sum())
            rms = float(np.sqrt(np.mean(e[mask]))) if k else 0.0
            rows.append(RegimeRow(name, c, 100.0 * k / rec.n, 100.0 * rms / scale,
                                  100.0 * float(e[mask].sum()) / total))
    return rows


def lagged_correlation(x: np.ndarray, r: np.ndarray, max_lag: int) -> tuple[float, int]:
    """The largest |Pearson correlation| of ``x`` shifted by -max_lag..max_lag samples
    with ``r``: (correlation, lag). A positive lag means ``r`` follows ``x``."""
    n = min(x.size, r.size)
    a = (x[:n] - x[:n].mean()) / (x[:n].std() or 1.0)
    b = (r[:n] - r[:n].mean()) / (r[:n].std() or 1.0)
    lags = correlation_lags(n, n)
    keep = np.abs(lags) <= min(max_lag, n - 2)
    lags = lags[keep]
    vals = correlate(b, a, method="fft")[keep] / (n - np.abs(lags))  # the overlap's mean
    k = int(np.argmax(np.abs(vals)))
    return float(np.clip(vals[k], -1.0, 1.0)), int(lags[k])


def events(x: np.ndarray) -> np.ndarray:
    """Indices of the edges and steps of a channel: changes above ``EVENT_SIGMAS`` robust
    standard deviations of its sample-to-sample changes (the median absolute deviation;
    for a piecewise-constant channel, whose changes are mostly zero, every change)."""
    d = np.diff(x)
    scale = float(median_abs_deviation(d, scale="normal"))
    if scale == 0.0:
        return np.flatnonzero(d != 0.0) + 1
    return np.flatnonzero(np.abs(d) > EVENT_SIGMAS * scale) + 1


def event_locked_energy(r: np.ndarray, idx: np.ndarray, half: int) -> tuple[float, float]:
    """(energy share [%], time share [%]) of ``r`` within +-``half`` samples of ``idx``."""
    n = r.size
    if idx.size == 0:
        return 0.0, 0.0
    mark = np.zeros(n + 1, dtype=int)
    np.add.at(mark, np.clip(idx - half, 0, n), 1)
    np.add.at(mark, np.clip(idx + half + 1, 0, n), -1)
    mask = np.cumsum(mark[:n]) > 0
    e = r.astype(float) ** 2
    return (100.0 * float(e[mask].sum()) / (float(e.sum()) or 1.0),
            100.0 * float(mask.mean()))


def unused_channel_check(res: Mapping[str, np.ndarray], rec: Recording,
                         used: set[str]) -> list[dict[str, float | str | bool]]:
    """How each residual lines up with every channel the model does not use.

    Per (unused channel, residual): the correlation with the channel's level at zero lag
    (``corr_level``) and the largest over +-``MAX_LAG_S`` (``corr_lag`` at ``lag_s``;
    positive: the residual follows the channel), the correlation of the channel's edges
    (|change|) with the residual's magnitude (``corr_edges``), and the residual energy
    within +-``EVENT_HALF_WIDTH_S`` of the channel's events (``event_energy_pct`` over
    ``event_time_pct`` of the time, ``n_events``). ``flag``: a correlation of at least
    ``CORRELATION_FLAG``, or an event-locked energy ``EVENT_FLAG`` times its time share.
    """
    dt = rec.dt
    max_lag = max(1, int(round(MAX_LAG_S / dt)))
    half = max(1, int(round(EVENT_HALF_WIDTH_S / dt)))
    out: list[dict[str, float | str | bool]] = []
    for name in rec.names:
        if name in used:
            continue
        x = np.asarray(rec[name], dtype=float)
        if x.size != rec.n or not np.all(np.isfinite(x)) or float(np.std(x)) == 0.0:
            continue
        edge = np.abs(np.gradient(x))
        idx = events(x)
        for c, r in res.items():
            if float(np.std(r)) == 0.0:
                continue
            lvl = float(np.corrcoef(x, r)[0, 1])
            lag_corr, lag = lagged_correlation(x, r, max_lag)
            edg = float(np.corrcoef(edge, np.abs(r))[0, 1]) if np.std(edge) > 0 else 0.0
            e_pct, t_pct = event_locked_energy(r, idx, half)
            locked = 0.0 < t_pct <= 50.0 and e_pct >= EVENT_FLAG * t_pct
            out.append({"channel": name, "residual": c, "corr_level": lvl,
                        "corr_lag": lag_corr, "lag_s": lag * dt, "corr_edges": edg,
                        "n_events": int(idx.size), "event_energy_pct": e_pct,
                        "event_time_pct": t_pct,
                        "flag": bool(max(abs(lvl), abs(lag_corr), abs(edg)) >= CORRELATION_FLAG
                                     or locked)})
    out.sort(key=lambda d: -max(abs(float(d["corr_lag"])), abs(float(d["corr_edges"]))))
    return out


def noise_floor(x: np.ndarray) -> float:
    """The standard deviation of a channel's white measurement noise, estimated from its
    second differences (robustly: the median absolute deviation), so that a smooth
    signal and its rare fast transients do not count as noise."""
    d2 = np.diff(np.asarray(x, dtype=float), 2)
    if d2.size == 0:
        return 0.0
    return float(median_abs_deviation(d2, scale="normal")) / np.sqrt(6.0)


def unexplained(res: Mapping[str, np.ndarray], rec: Recording,
                regimes: Mapping[str, np.ndarray] | None = None) -> list[dict[str, object]]:
    """Where a residual stays above the noise: per channel, the windows (``WINDOW_FRACTION``
    of the duration) in which the residual smoothed over ``SMOOTH_S`` has an rms above
    ``NOISE_FACTOR`` times the rms white noise at the channel's :func:`noise_floor` would
    leave after that smoothing, and above ``MATERIAL_PCT`` % of the channel's standard
    deviation. One entry per channel with such windows: {channel, windows [[start_s,
    end_s], ...] (adjacent ones merged), share_pct (of the channel's residual energy),
    noise_floor, rms_ratio (the windows' smoothed rms over the noise test's bound), why}.
    """
    n = rec.n
    k = max(1, int(round(SMOOTH_S / rec.dt)))
    w, edges = _window_edges(n)
    t = rec.t
    out: list[dict[str, object]] = []
    for c, r in res.items():
        r = np.asarray(r, dtype=float)
        sigma = noise_floor(rec[c])
        std = float(np.std(rec[c])) or 1.0
        bound = max(NOISE_FACTOR * sigma / np.sqrt(k), MATERIAL_PCT / 100.0 * std)
        smooth = np.convolve(r, np.ones(k) / k, mode="same")
        ms = np.add.reduceat(smooth**2, edges) / np.diff(np.append(edges, n))
        hot = np.sqrt(ms) > bound
        if not hot.any():
            continue
        e = r**2
        sums = np.add.reduceat(e, edges)
        share = 100.0 * float(sums[hot].sum()) / (float(e.sum()) or 1.0)
        spans: list[list[float]] = []
        mask = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(hot):
            a, b = float(t[edges[i]]), float(t[min(edges[i] + w, n) - 1])
            if spans and hot[i - 1]:  # adjacent to the last hot window: one span
                spans[-1][1] = b
            else:
                spans.append([a, b])
            mask[edges[i]:edges[i] + w] = True
        ratio = float(np.sqrt(np.mean(smooth[mask] ** 2)) / bound)
        unit = rec.units.get(c, "")
        why = (f"after the chosen effects the residual is {ratio:.1f} times the bound of "
               f"the noise test (noise floor {sigma:.3g} {unit}, {MATERIAL_PCT:g} % of the "
               f"channel's spread {std:.3g} {unit}) in {len(spans)} window(s) holding "
               f"{share:.0f} % of its residual energy")
        rows = [row for row in regime_table({c: r}, rec, regimes or {})
                if row.samples_pct >= 1.0]
        if rows:  # where the residual gathers: energy share over sample share
            top = max(rows, key=lambda row: row.concentration)
            if top.concentration >= 1.5:
                why += (f", gathered in regime {top.regime} ({top.concentration:.1f} times "
                        "its time share)")
        out.append({"channel": c, "windows": spans, "share_pct": share,
                    "noise_floor": sigma, "rms_ratio": ratio, "why": why})
    out.sort(key=lambda d: -float(d["share_pct"]))  # type: ignore[arg-type]
    return out
