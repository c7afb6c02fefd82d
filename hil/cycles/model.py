"""The load cycle: a time series of rod position and load, with where it came from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.plant.params import RigParams

__all__ = ["LoadCycle", "LOAD_KINDS"]

LOAD_KINDS = ("force", "p_load")


def _frozen(a: np.ndarray) -> np.ndarray:
    b = np.array(a, dtype=float)
    b.setflags(write=False)
    return b


@dataclass(frozen=True, eq=False)
class LoadCycle:
    """Rod position and load over time, as measured or synthesised on some machine.

    ``load`` is either the force the load puts on the rod [N] (+ = pulling it out, so a
    resistive load while extending is negative) or the cylinder load pressure
    p_load = p_pist - alpha*p_rod [Pa] (+ = piston side carries the load), as ``load_kind``
    says. ``x`` [m] is the rod position of the machine it was taken from, which need not
    fit the target rig: :func:`hil.cycles.scaling.scale_cycle` makes it fit.
    """

    name: str
    t: np.ndarray  # [s], strictly increasing
    x: np.ndarray  # [m]
    load: np.ndarray  # [N] or [Pa], see load_kind
    load_kind: str  # "force" or "p_load"
    source: str  # file or description

    def __post_init__(self) -> None:
        if self.load_kind not in LOAD_KINDS:
            raise ValueError(f"load_kind: expected one of {LOAD_KINDS}, but got "
                             f"{self.load_kind!r}")
        t, x, ld = (np.asarray(a, dtype=float) for a in (self.t, self.x, self.load))
        if t.ndim != 1 or t.shape[0] < 2:
            raise ValueError(f"{self.name}: t [s]: expected at least 2 samples, but got {t.shape}")
        if x.shape != t.shape or ld.shape != t.shape:
            raise ValueError(f"{self.name}: expected t, x and load of equal length, but got "
                             f"{t.shape}, {x.shape}, {ld.shape}")
        if not (np.isfinite(t).all() and np.isfinite(x).all() and np.isfinite(ld).all()):
            raise ValueError(f"{self.name}: expected finite samples, but got NaN or inf")
        if (np.diff(t) <= 0).any():
            raise ValueError(f"{self.name}: t [s]: expected strictly increasing, but it is not")
        object.__setattr__(self, "t", _frozen(t))
        object.__setattr__(self, "x", _frozen(x))
        object.__setattr__(self, "load", _frozen(ld))

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.t[-1] - self.t[0])

    def p_load_on(self, rig: RigParams) -> np.ndarray:
        """The load pressure [Pa] this load gives on ``rig``'s cylinder (static, no friction)."""
        if self.load_kind == "p_load":
            return np.array(self.load)
        return -np.asarray(self.load) / rig.cylinder.area_piston

    def force_on(self, rig: RigParams) -> np.ndarray:
        """The rod force [N] (+ = pulling) this load means on ``rig``'s cylinder."""
        if self.load_kind == "force":
            return np.array(self.load)
        return -np.asarray(self.load) * rig.cylinder.area_piston
