"""Where do simulation and recording differ: per channel, in time, by regime.

NRMSE [%] of a channel is ``100 * rms(sim - meas) / std(meas)`` over the samples scored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from recordings import Recording

#: a window is this fraction of the recording's duration [-]
WINDOW_FRACTION = 0.02
#: |correlation| above which an unused channel is reported as lining up [-]
CORRELATION_FLAG = 0.3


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


def windows(res: Mapping[str, np.ndarray], rec: Recording, top: int = 10) -> list[Window]:
    """The windows holding most residual energy, largest share first (all channels)."""
    n = rec.n
    w = max(10, int(round(WINDOW_FRACTION * n)))
    edges = np.arange(0, n, w)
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


def unused_channel_check(res: Mapping[str, np.ndarray], rec: Recording,
                         used: set[str]) -> list[dict[str, float | str | bool]]:
    """Correlation of each residual with the level and the edges (|d/dt|) of unused channels."""
    out: list[dict[str, float | str | bool]] = []
    for name in rec.names:
        if name in used:
            continue
        x = rec[name]
        if float(np.std(x)) == 0.0:
            continue
        edge = np.abs(np.gradient(x))
        for c, r in res.items():
            if float(np.std(r)) == 0.0:
                continue
            lvl = float(np.corrcoef(x, r)[0, 1])
            edg = float(np.corrcoef(edge, np.abs(r))[0, 1]) if np.std(edge) > 0 else 0.0
            out.append({"channel": name, "residual": c, "corr_level": lvl, "corr_edges": edg,
                        "flag": bool(max(abs(lvl), abs(edg)) >= CORRELATION_FLAG)})
    out.sort(key=lambda d: -max(abs(float(d["corr_level"])), abs(float(d["corr_edges"]))))
    return out
