"""Operating-regime classifiers (one per model; a model's ``regimes`` calls one of these).

A classifier maps a recording to named boolean masks, one value per sample. Masks may
overlap (a sample is both "moving +" and "accelerating"). Thresholds are named fields of
:class:`MotionThresholds`, relative to the recording's own peak speed and acceleration so
that one set serves axes of any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation
from scipy.signal import savgol_filter

from recordings import Recording


@dataclass(frozen=True)
class MotionThresholds:
    """Regime thresholds of a position-controlled axis."""

    #: |v| below this fraction of the peak speed counts as near-zero velocity [-]
    near_zero: float = 0.03
    #: speed band edges as fractions of the peak speed [-]
    bands: tuple[float, float] = (0.33, 0.66)
    #: |a| below this fraction of the peak acceleration is neither accel. nor decel. [-]
    accel: float = 0.1
    #: half width of the window around a velocity reversal [s]
    reversal_window: float = 0.05
    #: smoothing window of the velocity estimate [s]
    smooth: float = 0.011


def velocity_acceleration(x: np.ndarray, dt: float, smooth: float) -> tuple[np.ndarray, np.ndarray]:
    """Savitzky-Golay velocity [unit/s] and acceleration [unit/s^2] of a position signal."""
    win = max(5, int(round(smooth / dt)) | 1)
    v = savgol_filter(x, win, 3, deriv=1, delta=dt)
    a = savgol_filter(x, win, 3, deriv=2, delta=dt)
    return v, a


def motion_regimes(rec: Recording, position: str, th: MotionThresholds) -> dict[str, np.ndarray]:
    """Direction, speed band, near-zero velocity, reversal, accelerating/decelerating masks."""
    v, a = velocity_acceleration(rec[position], rec.dt, th.smooth)
    vmax = float(np.max(np.abs(v))) or 1.0
    amax = float(np.max(np.abs(a))) or 1.0
    speed = np.abs(v) / vmax
    zero = speed < th.near_zero
    moving = ~zero
    sign = np.sign(v)
    # a reversal: the sign of the velocity differs on both sides of a near-zero stretch
    rev = np.zeros(v.size, dtype=bool)
    idx = np.flatnonzero(moving)
    if idx.size > 1:
        flips = idx[1:][sign[idx[1:]] != sign[idx[:-1]]]
        prev = idx[:-1][sign[idx[1:]] != sign[idx[:-1]]]
        for i0, i1 in zip(prev, flips, strict=True):
            rev[(i0 + i1) // 2] = True
    half = max(1, int(round(th.reversal_window / rec.dt)))
    rev = binary_dilation(rev, iterations=half) if rev.any() else rev
    lo, hi = th.bands
    acc_on = np.abs(a) / amax >= th.accel
    return {
        "moving +": moving & (v > 0),
        "moving -": moving & (v < 0),
        "near-zero velocity": zero,
        "velocity reversal": rev,
        "speed low": moving & (speed < lo),
        "speed mid": (speed >= lo) & (speed < hi),
        "speed high": speed >= hi,
        "accelerating": acc_on & (a * v > 0) & moving,
        "decelerating": acc_on & (a * v < 0) & moving,
        "constant speed": ~acc_on & moving,
    }
