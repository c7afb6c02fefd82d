"""Outputs of a diagnosis: JSON summary, Markdown report, plots, updated model file.

Everything is written atomically: files go to a temporary directory beside the target
and are moved into place only once all of them are complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from diagnosis.diagnosis import Diagnosis, Located  # noqa: E402
from diagnosis.selection import (  # noqa: E402
    MIN_BIC_DROP,
    MIN_GAIN_PCT,
    MIN_TRAIN_GAIN_PCT,
    RESPONSE_RATIO,
    RESPONSE_WINDOW,
    TIE_BAND_PCT,
)
from eha_ctrl.paramfile import write_atomic  # noqa: E402
from eha_ctrl.provenance import markdown as provenance_markdown  # noqa: E402

PLOTS = ("residuals_before.png", "overlay.png", "regimes.png")


def _located(loc: Located) -> dict[str, Any]:
    return {
        "errors_pct": dict(loc.errors),
        "heldout_errors_pct": dict(loc.heldout_errors),
        "windows": [asdict(w) for w in loc.windows],
        "regimes": [dict(asdict(r), concentration=r.concentration) for r in loc.regimes],
        "unused_channels": list(loc.unused),
    }


def _unused_line(u: Mapping[str, Any]) -> str:
    corr = max(abs(float(u["corr_level"])), abs(float(u["corr_lag"])), abs(float(u["corr_edges"])))
    text = f"{u['channel']} (|corr| with the {u['residual']} residual {corr:.2f}"
    if abs(float(u["corr_lag"])) > abs(float(u["corr_level"])) and float(u["lag_s"]) != 0.0:
        text += f", at a lag of {float(u['lag_s']):+.3f} s"
    if float(u["event_time_pct"]) > 0:
        text += (f"; {float(u['event_energy_pct']):.0f} % of the residual energy within "
                 f"{float(u['event_time_pct']):.0f} % of the time, around its "
                 f"{int(u['n_events'])} events")
    return text + ")"


def summary(d: Diagnosis) -> dict[str, Any]:
    """The JSON-ready summary: mismatch, effects, fit before/after, all candidates."""
    sel = d.selection
    cands = [
        {"ids": list(f.ids), "heldout_gain_pct": f.heldout_gain_pct, "bic": f.bic,
         "aic": f.aic, "n_params": f.n_params, "values": {k: dict(v) for k, v in f.values.items()},
         "resolved": f.resolved, "success": f.success,
         "heldout_rms_by_channel": dict(f.heldout_channels)}
        for f in (*sel.singles, *sel.combos)
    ]
    return {
        "recording": d.recording.source,
        "model": d.model.name,
        "unused_channels": d.unused_channels,
        "mismatch": _located(d.before),
        "effects": d.effects,
        "nothing_missing": sel.nothing_missing,
        "unexplained": [dict(u) for u in d.unexplained],
        "alternatives": [list(a.ids) for a in sel.alternatives],
        "responses": [{"ids": list(ids), **{c: float(v) for c, v in r.items()}}
                      for ids, r in sel.responses.items()],
        "fit": {
            "before": dict(d.before.errors),
            "after": dict(d.after.errors),
            "heldout_before": dict(d.before.heldout_errors),
            "heldout_after": dict(d.after.heldout_errors),
            "regimes_after": _located(d.after)["regimes"],
        },
        "selection_rule": {"min_heldout_gain_pct": MIN_GAIN_PCT,
                           "min_train_gain_pct": MIN_TRAIN_GAIN_PCT, "min_bic_drop": MIN_BIC_DROP,
                           "tie_band_pct": TIE_BAND_PCT, "response_ratio": RESPONSE_RATIO,
                           "response_window_s": RESPONSE_WINDOW,
                           "holdout_start_s": float(d.recording.t[d.problem.heldout][0])},
        "candidates": cands,
    }


def _plot_residuals(d: Diagnosis, path: Path) -> None:
    rec = d.recording
    chans = list(d.before.residual)
    fig, axes = plt.subplots(len(chans), 1, figsize=(11, 2.6 * len(chans)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, c in zip(axes, chans, strict=True):
        ax.plot(rec.t, d.before.residual[c], lw=0.5, label="nominal")
        ax.plot(rec.t, d.after.residual[c], lw=0.5, label="with effects")
        for w in d.before.windows:
            if w.channel == c:
                ax.axvspan(w.start_s, w.end_s, color="tab:red", alpha=0.12)
        ax.set_ylabel(f"{c} residual [{rec.units[c]}]")
        ax.legend(loc="upper right", fontsize=7)
    axes[0].set_title("simulation - measurement (shaded: windows with most nominal residual)")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_overlay(d: Diagnosis, path: Path) -> None:
    rec = d.recording
    chans = list(d.before.residual)
    w = d.before.windows[0] if d.before.windows else None
    fig, axes = plt.subplots(len(chans), 2, figsize=(12, 2.8 * len(chans)), squeeze=False)
    for i, c in enumerate(chans):
        for j in range(2):
            ax = axes[i, j]
            m: slice | np.ndarray = slice(None)
            if j == 1 and w is not None:
                m = (rec.t >= w.start_s) & (rec.t <= w.end_s)
            ax.plot(rec.t[m], rec[c][m], "k", lw=0.8, label="measured")
            ax.plot(rec.t[m], d.before.sim[c][m], lw=0.7, label="nominal")
            ax.plot(rec.t[m], d.after.sim[c][m], lw=0.7, ls="--", label="with effects")
            ax.set_ylabel(f"{c} [{rec.units[c]}]")
        axes[i, 0].legend(fontsize=7)
    axes[0, 0].set_title("whole recording")
    axes[0, 1].set_title("window with most residual")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_regimes(d: Diagnosis, path: Path) -> None:
    chans = list(d.before.residual)
    fig, axes = plt.subplots(1, len(chans), figsize=(6 * len(chans), 4), squeeze=False)
    for ax, c in zip(axes[0], chans, strict=True):
        rb = [r for r in d.before.regimes if r.channel == c]
        ra = [r for r in d.after.regimes if r.channel == c]
        y = np.arange(len(rb))
        ax.barh(y - 0.2, [r.nrmse_pct for r in rb], 0.4, label="nominal")
        ax.barh(y + 0.2, [r.nrmse_pct for r in ra], 0.4, label="with effects")
        ax.set_yticks(y, [r.regime for r in rb], fontsize=8)
        ax.set_xlabel(f"{c} NRMSE in regime [%]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def markdown(d: Diagnosis, s: dict[str, Any]) -> str:
    """The Markdown report."""
    sel = d.selection
    out = [f"# Diagnosis of `{d.recording.source}` with model `{d.model.name}`", ""]
    out += ["## 1. Where do they differ", "",
            "| channel | NRMSE before [%] | held-out before [%] |",
            "|---|---|---|"]
    out += [f"| {c} | {_fmt(v)} | {_fmt(d.before.heldout_errors[c])} |"
            for c, v in d.before.errors.items()]
    out += ["", "Windows holding most residual energy:", "",
            "| start [s] | end [s] | channel | share [%] |", "|---|---|---|---|"]
    out += [f"| {w.start_s:.3f} | {w.end_s:.3f} | {w.channel} | {w.share_pct:.1f} |"
            for w in d.before.windows]
    out += ["", "Residual by regime (concentration = energy share / sample share):", "",
            "| regime | channel | samples [%] | NRMSE before [%] | NRMSE after [%] | "
            "energy before [%] | concentration before |", "|---|---|---|---|---|---|---|"]
    for rb, ra in zip(d.before.regimes, d.after.regimes, strict=True):
        out.append(f"| {rb.regime} | {rb.channel} | {rb.samples_pct:.1f} | {_fmt(rb.nrmse_pct)} | "
                   f"{_fmt(ra.nrmse_pct)} | {rb.energy_pct:.1f} | {rb.concentration:.2f} |")
    flagged = [u for u in d.before.unused if u["flag"]]
    out += ["", "Recorded channels the model does not use: "
            + ("; ".join(_unused_line(u) for u in flagged) if flagged
               else "none lines up with the residual"
               if d.before.unused else "none recorded"), ""]
    unused = d.unused_channels
    out += [f"Recorded channels the model does not use ({len(unused)}): "
            + (", ".join(f"{u['name']} [{u['unit']}]"
                         + (" (a response the model computes)" if u["response"] else "")
                         for u in unused) if unused else "none"),
            ""]
    out += ["## 2-3. What was left out, fitted", ""]
    if sel.nothing_missing:
        out += ["**Nothing missing**: no candidate effect pays for itself on held-out data "
                f"(gain >= {MIN_GAIN_PCT} %, training gain >= {MIN_TRAIN_GAIN_PCT} % and BIC "
                f"drop >= {MIN_BIC_DROP}).", ""]
    else:
        for e in d.effects:
            out.append(f"* **{e['id']}** ({e['title']}), held-out gain "
                       f"{float(e['heldout_gain_pct']):.1f} %:")
            for name, p in e["params"].items():
                out.append(f"  * {name} = {_fmt(p['value'])} ± {_fmt(p['stderr'])} {p['unit']}")
        if sel.alternatives:
            out += ["", "Equally supported on held-out data (within "
                    f"{TIE_BAND_PCT} %): " + "; ".join("+".join(a.ids) for a in sel.alternatives)]
        for ids, r in sel.responses.items():  # only sets with a predicted response
            out.append(f"* predicted {', '.join(r)} with {'+'.join(ids)}: rms deviation "
                       + ", ".join(f"{_fmt(v)} {d.recording.units[c]}" for c, v in r.items())
                       + f" (a set above {RESPONSE_RATIO} times the smallest disagrees)")
        out.append("")
    out += ["Candidates (held-out gain over nominal, BIC on training):", "",
            "| effects | k | held-out gain [%] | BIC |", "|---|---|---|---|"]
    for c in sorted(s["candidates"], key=lambda c: -c["heldout_gain_pct"]):
        out.append(f"| {'+'.join(c['ids'])} | {c['n_params']} | {c['heldout_gain_pct']:.2f} | "
                   f"{c['bic']:.0f} |")
    out += ["", "Not explained by the library: " + ("none: with the chosen effects no "
            "located residual stays above the noise." if not d.unexplained else ""), ""]
    for u in d.unexplained:
        spans = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in u["windows"][:6])
        more = f" and {len(u['windows']) - 6} more" if len(u["windows"]) > 6 else ""
        out.append(f"* **{u['channel']}**: {u['why']} ({spans}{more}).")
    if d.unexplained:
        out.append("")
    out += ["## 4. Fit before and after", "", "| channel | before [%] | after [%] | "
            "held-out before [%] | held-out after [%] |", "|---|---|---|---|---|"]
    for c in d.before.errors:
        out.append(f"| {c} | {_fmt(d.before.errors[c])} | {_fmt(d.after.errors[c])} | "
                   f"{_fmt(d.before.heldout_errors[c])} | {_fmt(d.after.heldout_errors[c])} |")
    out += ["", "Plots: " + ", ".join(f"![{p}]({p})" for p in PLOTS), "",
            "Updated model file: `model.toml`.", ""]
    return "\n".join(out)


def write_report(d: Diagnosis, directory: str | os.PathLike[str],
                 provenance: Mapping[str, Any] | None = None) -> Path:
    """Write report.md, summary.json, model.toml and the plots into ``directory``;
    ``provenance`` (:func:`eha_ctrl.provenance.provenance`) goes into summary.json's
    ``provenance`` key and the report's head."""
    target = Path(directory)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        s = summary(d)
        if provenance is not None:
            s["provenance"] = dict(provenance)
        (tmp / "summary.json").write_text(json.dumps(s, indent=1) + "\n")
        md = markdown(d, s)
        if provenance is not None:
            title, _, rest = md.partition("\n\n")
            md = f"{title}\n\n{provenance_markdown(provenance)}\n{rest}"
        (tmp / "report.md").write_text(md)
        (tmp / "model.toml").write_text(d.updated.to_toml())
        _plot_residuals(d, tmp / PLOTS[0])
        _plot_overlay(d, tmp / PLOTS[1])
        _plot_regimes(d, tmp / PLOTS[2])
        if not target.exists():
            os.replace(tmp, target)
        else:
            for f in tmp.iterdir():
                os.replace(f, target / f.name)
            tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def write_json(d: Diagnosis, path: str | os.PathLike[str],
               provenance: Mapping[str, Any] | None = None) -> None:
    """Write the summary as JSON, atomically, with ``provenance`` under its own key."""
    s = summary(d)
    if provenance is not None:
        s["provenance"] = dict(provenance)
    write_atomic(path, json.dumps(s, indent=1) + "\n")
