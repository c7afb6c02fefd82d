"""Synthetic EMPS-like recordings from a "truth" model (for tests and demonstrations).

A reference made of point-to-point moves (bang-bang acceleration, cruise, dwell) in both
directions and at several speeds is run through the closed loop of a truth model (the
nominal model with chosen effects added); Gaussian noise enters at the position sensor,
inside the loop, so the recorded control voltage carries it as on the real axis.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from diagnosis import emps
from diagnosis.effects import REGISTRY
from diagnosis.model import compose, full_vector
from recordings import Recording


@dataclass(frozen=True)
class MoveProfile:
    """Reference moves: each to a random target, then a dwell."""

    duration: float = 12.0  # [s]
    dt: float = 1e-3  # [s]
    stroke: tuple[float, float] = (0.0, 0.22)  # travel range [m]
    speed: tuple[float, float] = (0.02, 0.15)  # cruise speed range [m/s]
    accel: float = 1.5  # [m/s^2]
    dwell: tuple[float, float] = (0.1, 0.4)  # [s]


def reference(profile: MoveProfile, seed: int) -> np.ndarray:
    """Reference position qg [m], one value per sample."""
    rng = np.random.default_rng(seed)
    n = int(round(profile.duration / profile.dt))
    q = np.empty(n)
    x = 0.5 * sum(profile.stroke)
    k = 0
    a = profile.accel
    while k < n:
        target = rng.uniform(*profile.stroke)
        vmax = rng.uniform(*profile.speed)
        d = target - x
        dist = abs(d)
        t_acc = min(vmax / a, np.sqrt(dist / a))
        v_peak = a * t_acc
        t_cruise = max(0.0, (dist - a * t_acc**2) / v_peak) if v_peak > 0 else 0.0
        t_move = 2 * t_acc + t_cruise
        tt = np.arange(0.0, t_move, profile.dt)
        s = np.where(tt < t_acc, 0.5 * a * tt**2,
                     np.where(tt < t_acc + t_cruise, 0.5 * a * t_acc**2 + v_peak * (tt - t_acc),
                              dist - 0.5 * a * np.clip(t_move - tt, 0, None) ** 2))
        seg = x + np.sign(d) * s
        dwell = np.full(int(rng.uniform(*profile.dwell) / profile.dt), target)
        seg = np.concatenate([seg, dwell])
        m = min(seg.size, n - k)
        q[k:k + m] = seg[:m]
        k += m
        x = target
    return q


def synthesise(
    truth: Mapping[str, Mapping[str, float]],
    *,
    model: emps.EmpsModel | None = None,
    noise: float = 5e-7,
    resolution: float = 0.0,
    profile: MoveProfile | None = None,
    seed: int = 0,
    external_force: np.ndarray | None = None,
) -> Recording:
    """A recording (t, qg, qm, vir) of the EMPS model with effects ``truth`` added.

    ``truth[effect_id][param]`` are the hidden effect values; ``noise`` is the standard
    deviation [m] of the position-sensor noise inside the loop; ``resolution`` [m] the
    quantisation step of the sensor (0 = none); ``external_force`` [N], one value per
    sample, acts on the truth's moving mass and is not recorded.
    """
    model = model or emps.load_model()
    profile = profile or MoveProfile()
    qg = reference(profile, seed)
    n = qg.size
    t = np.arange(n) * profile.dt
    effects = [REGISTRY.get(k) for k in truth]
    vec = compose(model, effects, truth, full_vector(model))
    rng = np.random.default_rng(seed + 1)
    fext = np.zeros(n) if external_force is None else np.asarray(external_force, dtype=float)
    start = Recording.from_arrays({"t": t, "qg": qg, "qm": np.full(n, qg[0]), "f_ext": fext},
                                  {"t": "s", "qg": "m", "qm": "m", "f_ext": "N"},
                                  source="<synthetic>")
    out = emps.run(model.p, vec, start, noise=rng.normal(0.0, noise, n),
                   resolution=resolution)
    name = "+".join(truth) or "nominal"
    return Recording.from_arrays(
        {"t": t, "qg": qg, "qm": out["qm"], "vir": out["vir"]},
        {"t": "s", "qg": "m", "qm": "m", "vir": "V"}, source=f"<synthetic {name}, seed {seed}>",
    )
