"""Tracking metrics of a load-cycle run: RMSE, ITAE, request-to-speed delay.

>>> t = np.arange(0.0, 10.0, 1e-3)
>>> ref = np.sin(t)
>>> round(delay_ms(t, ref, np.sin(t - 0.05), max_lag=0.3), 1)
50.0
"""

from __future__ import annotations

import numpy as np

__all__ = ["itae", "rmse_mm", "delay_ms"]


def _pair(t: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
    t, a, b = (np.asarray(z, dtype=float) for z in (t, a, b))
    if not (t.ndim == 1 and a.shape == t.shape and b.shape == t.shape and t.size >= 2):
        raise ValueError(f"expected t, reference and actual of equal length >= 2, but got "
                         f"{t.shape}, {a.shape}, {b.shape}")
    return t, a, b


def rmse_mm(x_ref: np.ndarray, x: np.ndarray) -> float:
    """Root-mean-square position error [mm] from positions in [m]."""
    e = np.asarray(x_ref, dtype=float) - np.asarray(x, dtype=float)
    if e.size == 0:
        raise ValueError("expected at least one sample, but got none")
    return float(np.sqrt(np.mean(e * e)) * 1e3)


def itae(t: np.ndarray, x_ref: np.ndarray, x: np.ndarray) -> float:
    """Integral of time times absolute error [m*s^2]: int (t - t0)*|x_ref - x| dt.

    The paper reports 34 (in m*s^2, printed "ms^2") over its 55 s cycle with 75 mm RMSE.
    """
    t, a, b = _pair(t, x_ref, x)
    tt = t - t[0]
    y = tt * np.abs(a - b)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _lagged_corr(a: np.ndarray, b: np.ndarray, kmax: int) -> np.ndarray:
    """corr(a[:n-k], b[k:]) for k = 0..kmax, from FFT cross-sums and cumulative sums."""
    from scipy.signal import correlate

    n = a.shape[0]
    full = correlate(b, a, mode="full", method="fft")  # index n-1+k: sum a[i]*b[i+k]
    k = np.arange(kmax + 1)
    m = (n - k).astype(float)
    s_ab = full[n - 1 + k]
    ca = np.concatenate(([0.0], np.cumsum(a)))
    caa = np.concatenate(([0.0], np.cumsum(a * a)))
    cb = np.concatenate(([0.0], np.cumsum(b[::-1])))  # cb[j] = sum of the last j of b
    cbb = np.concatenate(([0.0], np.cumsum((b * b)[::-1])))
    s_a, s_aa = ca[n - k], caa[n - k]
    s_b, s_bb = cb[n - k], cbb[n - k]
    cov = s_ab - s_a * s_b / m
    var = np.maximum(s_aa - s_a * s_a / m, 0.0) * np.maximum(s_bb - s_b * s_b / m, 0.0)
    return np.where(var > 0, cov / np.sqrt(np.where(var > 0, var, 1.0)), 0.0)


def delay_ms(t: np.ndarray, request: np.ndarray, actual: np.ndarray, *,
             max_lag: float) -> float:
    """Delay of ``actual`` behind ``request`` [ms] by cross-correlation, |lag| <= max_lag [s].

    Negative means ``actual`` leads (possible when a feedback loop shapes the request from
    a reference that the actual value is compared with).

    Both are resampled onto a uniform grid; for every lag k the correlation coefficient of
    the overlapping parts request[:n-k] and actual[k:] is computed, and the lag of the
    largest one is refined by a parabola through its neighbours.
    """
    t, a, b = _pair(t, request, actual)
    dt = float(np.median(np.diff(t)))
    tu = t[0] + dt * np.arange(int((t[-1] - t[0]) / dt) + 1)
    a = np.interp(tu, t, a)
    b = np.interp(tu, t, b)
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        raise ValueError("expected signals that vary, but got a constant")
    kmax = int(round(max_lag / dt))
    if kmax < 1 or kmax >= tu.size - 1:
        raise ValueError(f"max_lag [s]: expected between {dt} and the run length, but got "
                         f"{max_lag}")
    fwd = _lagged_corr(a - a.mean(), b - b.mean(), kmax)  # lags 0..kmax
    back = _lagged_corr(b - b.mean(), a - a.mean(), kmax)  # lags 0..-kmax
    c = np.concatenate((back[:0:-1], fwd))  # lags -kmax..kmax
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den != 0:
            frac = 0.5 * (c[i - 1] - c[i + 1]) / den
    return float((i - kmax + frac) * dt * 1e3)
