"""Plots of plant traces (matplotlib, no display needed)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.plant import L, Trace  # noqa: E402


def save_figure(fig: plt.Figure, path: str | os.PathLike[str], dpi: int = 110) -> None:
    """Save atomically: a kill mid-write leaves no truncated image."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=p.stem + ".", suffix=p.suffix, dir=p.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)


def plot_trace(trace: Trace, cmds: np.ndarray, title: str = "") -> plt.Figure:
    """Five stacked panels: position/velocity, pressures, motor, force, valves."""
    t = trace.t
    fig, ax = plt.subplots(5, 1, sharex=True, figsize=(10, 12))
    ax[0].plot(t, trace.x * 1e3, label="position [mm]")
    a2 = ax[0].twinx()
    a2.plot(t, trace.v * 1e3, color="C1", lw=0.8, label="velocity [mm/s]")
    ax[0].set_ylabel("x [mm]")
    a2.set_ylabel("v [mm/s]", color="C1")
    for idx, name in ((L.A_P_PIST, "p_pist"), (L.A_P_ROD, "p_rod"), (L.A_P_A, "p_A"),
                      (L.A_P_B, "p_B")):
        ax[1].plot(t, trace.alg[:, idx] / 1e5, lw=0.8, label=name)
    ax[1].set_ylabel("pressure [bar abs]")
    ax[1].legend(loc="upper right", ncol=4, fontsize=8)
    ax[2].plot(t, trace.y[:, L.OMEGA] * 60 / (2 * np.pi), label="speed")
    ax[2].plot(t, cmds[:, L.C_SPEED] * 60 / (2 * np.pi), "--", lw=0.8, label="request")
    ax[2].set_ylabel("motor [rpm]")
    ax[2].legend(loc="upper right", fontsize=8)
    ax[3].plot(t, trace.alg[:, L.A_F_LC] / 1e3, label="load cell")
    ax[3].plot(t, cmds[:, L.C_FORCE] / 1e3, "--", lw=0.8, label="set-point")
    ax[3].set_ylabel("force [kN]")
    ax[3].legend(loc="upper right", fontsize=8)
    for idx, name in ((L.S_LHP, "LH_pist"), (L.S_LHR, "LH_rod"), (L.S_DP, "Diff_pist"),
                      (L.S_DR, "Diff_rod")):
        ax[4].plot(t, trace.aux[:, idx], lw=0.8, label=name)
    ax[4].set_ylabel("opening [-]")
    ax[4].set_xlabel("time [s]")
    ax[4].legend(loc="upper right", ncol=4, fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
