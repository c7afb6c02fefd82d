"""Scaling a load cycle onto a rig: the four steps of paper 002, sec. 3.3.

1. Scale the load pressure so that it stays inside the operational pressure: where the
   peak of p_load exceeds ``p_max`` pushing (piston side) or ``-alpha*p_max`` pulling (rod
   side), the whole profile is scaled down until the binding one just reaches its limit;
   p_max = relief setting - ``pressure_margin``. A load inside the limits is kept.
2. Filter the position with a zero-phase Butterworth low-pass (``scipy.signal.sosfiltfilt``)
   and differentiate it; scale the velocity down so that its peak stays within
   ``velocity_fraction`` of the rig's maximum velocity in the binding direction. The maximum
   follows from the pump displacement D and the lower of the motor's and the pump's speed
   limits: v_ext = D*n/A_pist, v_ret = D*n/A_ann (0.208 m/s and 0.309 m/s on the reference
   rig). In addition (not in the paper's list, but an operational limit all the same) the
   velocity is scaled down further if the peak cylinder power |F*v| would exceed
   ``power_fraction`` of the inverter's power limit.
3. Integrate the scaled velocity into a new rod position.
4. If the stroke no longer fits between the end stops (less ``stroke_margin`` at each end),
   shorten the time during which the rod moves: every moving sample's time step is
   multiplied by the same factor, so velocities are kept and the travel shrinks by that
   factor. Standstill keeps its duration.

This changes the gradients of the profiles as well as their values (as the paper notes).
The result is resampled onto the rig's control period.

>>> from hil.plant.params import load_rig
>>> rig = load_rig()
>>> [round(v, 3) for v in max_velocity(rig)]
[0.208, 0.309]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

from eha_ctrl.paramfile import param
from hil.cycles.model import LoadCycle
from hil.plant.params import RigParams

__all__ = ["ScaledCycle", "ScalingParams", "REFERENCE_SCALING", "max_velocity",
           "pressure_limit", "scale_cycle", "to_rig", "linear_scaled"]


@dataclass(frozen=True)
class ScalingParams:
    """Settings of the scaling procedure (all explicit; see ``REFERENCE_SCALING``)."""

    pressure_margin: float = param("Pa", 0.0, 1e8, doc="below the relief setting")
    velocity_fraction: float = param("-", 0.05, 1.0, doc="of the ideal maximum velocity")
    filter_cutoff: float = param("Hz", 0.05, 100.0, doc="zero-phase low-pass of the position")
    filter_order: int = param("-", 1, 8, doc="Butterworth order (applied forward and back)")
    stroke_margin: float = param("m", 0.0, 1.0, doc="kept free at each end stop")
    power_fraction: float = param("-", 0.05, 1.0, doc="peak |F*v| / inverter power limit")
    moving_velocity: float = param("m/s", 1e-5, 0.1, doc="|v| above which the rod moves")
    period: float = param("s", 1e-4, 0.1, doc="sample period of the result")


REFERENCE_SCALING = ScalingParams(
    pressure_margin=50e5,  # 200 bar operational on a 250 bar relief
    velocity_fraction=0.9,  # headroom for leakage and the speed loop
    filter_cutoff=2.0,
    filter_order=2,
    stroke_margin=0.015,
    power_fraction=0.7,  # 4.2 kW at the rod for the 6 kW drive (pump and motor losses)
    moving_velocity=2e-3,
    period=1e-3,
)


def max_velocity(rig: RigParams) -> tuple[float, float]:
    """Ideal maximum rod velocity [m/s] extending and retracting (no leakage)."""
    n = min(rig.inverter.max_speed, rig.pump.max_speed) / 60.0  # [rev/s]
    q = rig.pump.displacement * n
    return q / rig.cylinder.area_piston, q / rig.cylinder.area_annulus


def pressure_limit(rig: RigParams, params: ScalingParams) -> float:
    """Highest chamber pressure a scaled cycle may ask for [Pa, relative]."""
    p = rig.relief.setting - params.pressure_margin
    if p <= 0:
        raise ValueError(f"pressure_margin [Pa]: expected < relief setting "
                         f"{rig.relief.setting:.0f}, but got {params.pressure_margin}")
    return p


@dataclass(frozen=True, eq=False)
class ScaledCycle:
    """A cycle fitted to a rig, sampled at the rig's control period."""

    name: str
    t: np.ndarray  # [s] from 0
    x: np.ndarray  # [m] rod position reference
    v: np.ndarray  # [m/s] velocity reference (feed-forward)
    force: np.ndarray  # [N] rig force set-point, + = pulling
    load_scale: float  # [-] factor applied to the load pressure (step 1)
    velocity_scale: float  # [-] factor applied to the velocity (step 2)
    time_scale: float  # [-] factor on the moving time (step 4; 1 = untouched)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def peak_power(self) -> float:
        """max |F*v| [W] of the reference."""
        return float(np.max(np.abs(self.force * self.v)))


def _lowpass(t: np.ndarray, x: np.ndarray, p: ScalingParams) -> tuple[np.ndarray, float]:
    dt = float(np.median(np.diff(t)))
    fs = 1.0 / dt
    if p.filter_cutoff >= 0.5 * fs:
        raise ValueError(f"filter_cutoff [Hz]: expected < half the sample rate {0.5 * fs:g}, "
                         f"but got {p.filter_cutoff}")
    tu = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    xu = np.interp(tu, t, x)
    sos = butter(p.filter_order, p.filter_cutoff, fs=fs, output="sos")
    if xu.shape[0] <= 3 * (2 * sos.shape[0] + 1):
        raise ValueError(f"load cycle: expected more than {3 * (2 * sos.shape[0] + 1)} "
                         f"samples to filter, but got {xu.shape[0]}")
    return sosfiltfilt(sos, xu), dt


def scale_cycle(cycle: LoadCycle, rig: RigParams, params: ScalingParams) -> ScaledCycle:
    """Fit ``cycle`` to ``rig`` with the four steps in the module docstring."""
    c = rig.cylinder
    t = cycle.t - cycle.t[0]
    # 1. load pressure into [-alpha*p_max, p_max]
    p_max = pressure_limit(rig, params)
    pl = cycle.p_load_on(rig)
    ratios = []
    if pl.max() > 0:
        ratios.append(p_max / pl.max())
    if pl.min() < 0:
        ratios.append(c.alpha * p_max / -pl.min())
    k_load = min([1.0, *ratios])
    # 2. zero-phase filter, differentiate, scale to the velocity limit
    xf, dt = _lowpass(t, cycle.x, params)
    tu = dt * np.arange(xf.shape[0])
    v = np.gradient(xf, dt)
    v_ext, v_ret = max_velocity(rig)
    ratios = []
    if v.max() > 0:
        ratios.append(params.velocity_fraction * v_ext / v.max())
    if v.min() < 0:
        ratios.append(params.velocity_fraction * v_ret / -v.min())
    plu = np.interp(tu, t, pl) * k_load
    p_peak = float(np.max(np.abs(plu * c.area_piston * v)))
    if p_peak > 0:
        ratios.append(params.power_fraction * rig.inverter.power_limit / p_peak)
    k_vel = min([1.0, *ratios])
    v = v * k_vel
    # 3. integrate
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)))
    # 4. shorten the moving time if the stroke does not fit
    room = c.stroke - 2.0 * params.stroke_margin
    if room <= 0:
        raise ValueError(f"stroke_margin [m]: expected < half the stroke {c.stroke / 2}, "
                         f"but got {params.stroke_margin}")
    span = float(x.max() - x.min())
    k_time = min(1.0, room / span) if span > 0 else 1.0
    steps = np.full(tu.shape[0], dt)
    if k_time < 1.0:
        moving = np.abs(v) > params.moving_velocity
        steps[moving] *= k_time
        # the travel made below moving_velocity is kept: iterate until it fits
        for _ in range(20):
            x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * steps[1:])))
            span = float(x.max() - x.min())
            if span <= room * (1 + 1e-9):
                break
            steps[moving] *= room / span
        k_time = float(steps[moving].mean() / dt) if moving.any() else 1.0
    tn = np.concatenate(([0.0], np.cumsum(steps[1:])))
    x = x - x.min() + params.stroke_margin + 0.5 * (room - (x.max() - x.min()))
    # resample onto the control period
    out_t = params.period * np.arange(int(math.floor(tn[-1] / params.period + 1e-9)) + 1)
    xo = np.interp(out_t, tn, x)
    vo = np.interp(out_t, tn, v)
    fo = -np.interp(out_t, tn, plu) * c.area_piston
    return ScaledCycle(cycle.name, out_t, xo, vo, fo, float(k_load), float(k_vel),
                       float(k_time))


def to_rig(cycle: LoadCycle, rig: RigParams, params: ScalingParams) -> ScaledCycle:
    """A cycle already sized for ``rig`` (no scaling): filtered, differentiated, resampled.

    Raises ValueError if it leaves the stroke, the pressure or the velocity limits.
    """
    c = rig.cylinder
    t = cycle.t - cycle.t[0]
    xf, dt = _lowpass(t, cycle.x, params)
    tu = dt * np.arange(xf.shape[0])
    v = np.gradient(xf, dt)
    v_ext, v_ret = max_velocity(rig)
    if v.max() > v_ext or -v.min() > v_ret:
        raise ValueError(f"{cycle.name}: expected velocities within [-{v_ret:.3f}, "
                         f"{v_ext:.3f}] m/s, but got [{v.min():.3f}, {v.max():.3f}]")
    if xf.min() < 0 or xf.max() > c.stroke:
        raise ValueError(f"{cycle.name}: expected positions within [0, {c.stroke}] m, but got "
                         f"[{xf.min():.4f}, {xf.max():.4f}]")
    pl = cycle.p_load_on(rig)
    p_max = pressure_limit(rig, params)
    if pl.max() > p_max or pl.min() < -c.alpha * p_max:
        raise ValueError(f"{cycle.name}: expected load pressures within the operational "
                         f"limit {p_max / 1e5:.0f} bar, but got [{pl.min() / 1e5:.1f}, "
                         f"{pl.max() / 1e5:.1f}] bar")
    out_t = params.period * np.arange(int(math.floor(tu[-1] / params.period + 1e-9)) + 1)
    fo = -np.interp(out_t, t, pl) * c.area_piston
    return ScaledCycle(cycle.name, out_t, np.interp(out_t, tu, xf), np.interp(out_t, tu, v),
                       fo, 1.0, 1.0, 1.0)


def linear_scaled(sc: ScaledCycle, velocity: float, force: float) -> ScaledCycle:
    """The cycle with velocity and load multiplied by constant factors (Table 4.2 grid).

    The time base is kept, so the travel shrinks with the velocity; the position is the
    integral of the scaled velocity, anchored at the mid-point of the original range.
    """
    if not (0 < velocity <= 1.0 and 0 < force <= 1.0):
        raise ValueError(f"scale factors: expected 0 < value <= 1, but got velocity={velocity}, "
                         f"force={force}")
    mid = 0.5 * (sc.x.max() + sc.x.min())
    x = mid + velocity * (sc.x - mid)
    return ScaledCycle(f"{sc.name} ({velocity:.0%} v, {force:.0%} F)", sc.t, x,
                       sc.v * velocity, sc.force * force, sc.load_scale * force,
                       sc.velocity_scale * velocity, sc.time_scale)
