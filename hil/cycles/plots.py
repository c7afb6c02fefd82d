"""Figures of the load-cycle and energy analysis (matplotlib, no display needed).

* :func:`plot_cycle` — Fig. 4.4 of paper 002: positions and accumulator pressure,
  pressures, quadrant, valve currents and Diff valve states, velocities.
* :func:`plot_efficiency_map` — Fig. 4.3: efficiency per quadrant over velocity and force,
  with isolines of cylinder power 0.5, 2 and 4 kW.
* :func:`plot_losses` — loss breakdown per component as a bar chart.
* :func:`plot_grid` — eta2 and DR over a velocity x force scaling grid (Table 4.2).
* :func:`plot_energy_table` — eta1, eta2 and DR per cycle as bars (Table 4.1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from hil.plant import L  # noqa: E402
from hil.plant.params import RigParams  # noqa: E402

__all__ = ["plot_cycle", "plot_efficiency_map", "plot_energy_table", "plot_grid", "plot_losses"]

ISOLINES_W = (500.0, 2000.0, 4000.0)


def plot_cycle(run: Any, rig: RigParams, *, t_max: float | None, title: str) -> plt.Figure:
    """Five panels like Fig. 4.4 (``run`` is a :class:`hil.cycles.runner.CycleRun`)."""
    from hil.cycles.runner import pump_velocity

    k = slice(None) if t_max is None else run.t <= t_max
    t = run.t[k]
    fig, ax = plt.subplots(5, 1, sharex=True, figsize=(10, 13))
    ax[0].plot(t, run.x_ref[k] * 1e3, "k--", lw=0.9, label="x reference")
    ax[0].plot(t, run.x[k] * 1e3, lw=1.0, label="x")
    ax[0].set_ylabel("position [mm]")
    a2 = ax[0].twinx()
    a2.plot(t, run.alg[k, L.A_P_LP] / 1e5, color="C3", lw=0.8, label="p_acc")
    a2.set_ylabel("p_acc [bar abs]", color="C3")
    ax[0].legend(loc="upper left", fontsize=8)
    for idx, name in ((L.A_P_PIST, "p_pist"), (L.A_P_ROD, "p_rod"), (L.A_P_A, "p_A"),
                      (L.A_P_B, "p_B")):
        ax[1].plot(t, run.alg[k, idx] / 1e5, lw=0.8, label=name)
    ax[1].set_ylabel("pressure [bar abs]")
    ax[1].legend(loc="upper right", ncol=4, fontsize=8)
    ax[2].step(t, run.quadrant[k], where="post", lw=1.0)
    ax[2].set_yticks([0, 1, 2, 3, 4], ["hold", "Q1", "Q2", "Q3", "Q4"])
    ax[2].set_ylabel("quadrant")
    ax[3].plot(t, run.meas[k, L.M_I_LHP], lw=0.8, label="I LH_pist")
    ax[3].plot(t, run.meas[k, L.M_I_LHR], lw=0.8, label="I LH_rod")
    ax[3].set_ylabel("current [A]")
    a3 = ax[3].twinx()
    a3.step(t, run.meas[k, L.M_DIFF_PIST], where="post", color="C2", lw=0.7, label="Diff_pist")
    a3.step(t, run.meas[k, L.M_DIFF_ROD] * 0.9, where="post", color="C4", lw=0.7,
            label="Diff_rod (x0.9)")
    a3.set_ylabel("Diff valve [on/off]")
    ax[3].legend(loc="upper left", fontsize=8)
    a3.legend(loc="upper right", fontsize=8)
    ax[4].plot(t, run.v_ref[k] * 1e3, "k--", lw=0.9, label="reference (feed-forward)")
    ax[4].plot(t, run.v_req[k] * 1e3, lw=0.8, label="request")
    ax[4].plot(t, run.v[k] * 1e3, lw=1.0, label="actual")
    ax[4].plot(t, pump_velocity(run, rig)[k] * 1e3, lw=0.7, label="f(rpm)")
    ax[4].set_ylabel("velocity [mm/s]")
    ax[4].set_xlabel("time [s]")
    ax[4].legend(loc="upper right", ncol=4, fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_efficiency_map(results: Sequence[Mapping[str, Any]], *, title: str) -> plt.Figure:
    """Contour of eta over rod velocity [mm/s] and load force [kN], one patch per quadrant.

    Points are placed at their measured mean velocity and force; invalid points (force or
    velocity not reached) are drawn as crosses and left out of the contour.
    """
    fig, ax = plt.subplots(figsize=(10, 7.5))
    levels = np.linspace(0.0, 1.0, 21)
    cs = None
    peaks: dict[str, float] = {}
    for q in ("Q1", "Q2", "Q3", "Q4"):
        pts = [r for r in results if r["quadrant"] == q and r["valid"]]
        bad = [r for r in results if r["quadrant"] == q and not r["valid"]]
        if bad:
            ax.plot([r["v"] * 1e3 for r in bad], [r["force"] / 1e3 for r in bad], "x",
                    color="0.5", ms=4)
        if len(pts) < 3:
            continue
        v = np.array([r["v"] for r in pts]) * 1e3
        f = np.array([r["force"] for r in pts]) / 1e3
        eta = np.clip(np.array([r["eta"] for r in pts]), 0.0, 1.0)
        try:
            tri = Triangulation(v, f)
            cs = ax.tricontourf(tri, eta, levels=levels, cmap="viridis")
        except (ValueError, RuntimeError):  # degenerate (collinear) points
            pass
        ax.plot(v, f, ".", color="k", ms=3)
        best = pts[int(np.argmax(eta))]
        ax.plot(best["v"] * 1e3, best["force"] / 1e3, "*", color="r", ms=10)
        peaks[q] = 100 * float(max(eta))
    vmax = max(abs(r["v"]) for r in results) * 1e3 * 1.05
    fmax = max(abs(r["force"]) for r in results) / 1e3 * 1.05
    vv = np.linspace(-vmax, vmax, 801)
    vv = vv[np.abs(vv) > 1e-6]
    for p in ISOLINES_W:
        ff = p / np.abs(vv)  # [kN] with v in mm/s: P[W] = F[kN]*v[mm/s]
        for sgn in (1, -1):
            m = ff <= fmax
            ax.plot(vv[m], sgn * ff[m], "w--", lw=0.8)
        xl = 0.8 * vmax
        if p / xl < fmax:
            ax.text(xl, -p / xl, f"{p / 1e3:g} kW", color="w", fontsize=8, ha="center",
                    va="center", bbox={"facecolor": "0.3", "alpha": 0.6, "edgecolor": "none"})
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    for q, (x, y) in {"Q1": (0.5, -0.97), "Q2": (0.5, 0.92), "Q3": (-0.5, 0.92),
                      "Q4": (-0.5, -0.97)}.items():
        label = q + (f"  (max {peaks[q]:.0f} %, red star)" if q in peaks else "")
        ax.text(x * vmax, y * fmax, label, ha="center", fontsize=10, weight="bold",
                bbox={"facecolor": "w", "alpha": 0.8, "edgecolor": "none"})
    ax.set_xlim(-vmax, vmax)
    ax.set_ylim(-fmax, fmax)
    ax.set_xlabel("rod velocity [mm/s] (+ extending)")
    ax.set_ylabel("load force [kN] (+ pulling)")
    if cs is not None:
        fig.colorbar(cs, ax=ax, label="efficiency (Eq. 4.2) [-]")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def plot_losses(groups: Mapping[str, float], *, title: str) -> plt.Figure:
    """Horizontal bar chart of losses [J] per component group, with shares."""
    names = list(groups)
    vals = np.array([groups[n] for n in names]) / 1e3
    total = vals.sum()
    fig, ax = plt.subplots(figsize=(9, 0.5 * len(names) + 1.5))
    y = np.arange(len(names))
    ax.barh(y, vals, color="C0")
    for i, v in enumerate(vals):
        share = 100 * v / total if total > 0 else 0.0
        ax.text(v, i, f" {v:.2f} kJ ({share:.1f} %)", va="center", fontsize=8)
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xlabel("energy loss [kJ]")
    ax.set_xlim(0, max(vals.max(), 1e-9) * 1.35)
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def plot_grid(cell: Mapping[tuple[float, float], Mapping[str, Any]], levels: Sequence[float], *,
              title: str) -> plt.Figure:
    """eta2 and DR as annotated heat maps over velocity scale (rows) x force scale (columns);
    ``cell[(v, f)]`` holds ``eta2`` and ``dr`` of one grid cell."""
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    for a, key, label in ((ax[0], "eta2", "eta2 [-]"), (ax[1], "dr", "DR [-]")):
        z = np.array([[cell[(v, f)][key] for f in levels] for v in levels])
        im = a.imshow(z, origin="lower", cmap="viridis" if key == "eta2" else "magma_r")
        a.set_xticks(range(len(levels)), [f"{f:.0%}" for f in levels])
        a.set_yticks(range(len(levels)), [f"{v:.0%}" for v in levels])
        a.set_xlabel("force scale")
        a.set_ylabel("velocity scale")
        for i in range(len(levels)):
            for j in range(len(levels)):
                r_, g_, b_, _ = im.cmap(im.norm(z[i, j]))
                ink = "k" if 0.299 * r_ + 0.587 * g_ + 0.114 * b_ > 0.5 else "w"
                a.text(j, i, f"{z[i, j]:.2f}", ha="center", va="center", color=ink, fontsize=8)
        fig.colorbar(im, ax=a, label=label)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_energy_table(cols: Mapping[str, Mapping[str, float]], *, title: str) -> plt.Figure:
    """eta1 and eta2 (left) and DR (right) per cycle; ``cols[name]`` holds ``eta1``,
    ``eta2`` and ``dr``."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(cols))
    for k, (key, label) in enumerate((("eta1", "eta1"), ("eta2", "eta2"))):
        ax[0].bar(x + (k - 0.5) * 0.4, [c[key] for c in cols.values()], 0.4, label=label)
    ax[0].set_ylabel("efficiency [-]")
    ax[0].legend()
    ax[1].bar(x, [c["dr"] for c in cols.values()], 0.6, color="C3")
    ax[1].set_ylabel("dissipation ratio [-]")
    for a in ax:
        a.set_xticks(x, list(cols), rotation=40, ha="right", fontsize=8)
        a.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
