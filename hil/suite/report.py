"""Suite report: Markdown table, ``summary.json`` and plots per group (paper 002 Figs 4.1/4.2).

``summary.json`` stays a plain list of case records (scripts index it by case); where the
results came from (version, command line, parameter files with their SHA-256) is written
beside it as ``provenance.json`` and at the head of ``report.md``
(:func:`eha_ctrl.provenance.provenance`). Every file is written atomically (temporary file
in the same directory, then rename).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from eha_ctrl.paramfile import write_atomic
from eha_ctrl.provenance import markdown as provenance_markdown


def _save_fig(fig: Any, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp.png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.0f}"
    if isinstance(x, list):
        return "→".join(x) if x else "-"
    return str(x)


COLUMNS = (
    ("case", "case"), ("expected_sequence", "expected"), ("sequence", "taken"),
    ("extra_switches", "extra"), ("peak_velocity_deviation_mm_s", "peak dev [mm/s]"),
    ("rms_velocity_deviation_mm_s", "RMS dev [mm/s]"),
    ("late_velocity_deviation_mm_s", "dev after 0.3 s [mm/s]"),
    ("settling_time_s", "settling [s]"), ("rest_s", "rest [s]"),
    ("min_abs_pressure_bar", "min port p [bar]"), ("peak_pressure_bar", "peak p [bar]"),
    ("feasible_delivered_pct", "of feasible v [%]"),
    ("energy_electric_J", "EHA E_el [J]"), ("energy_accumulator_J", "EHA E_acc [J]"),
    ("energy_load_J", "EHA E_load [J]"), ("energy_loss_J", "EHA E_loss [J]"),
    ("energy_rig_supply_J", "rig E_supply [J]"), ("passed", "pass"),
)
#: what the energy columns hold (below the pass counts)
ENERGY_NOTE = ("Energies: the EHA's electric input, into its accumulator, the load's work on "
               "its rod and its own losses (inverter and motor to cylinder); the load rig's "
               "supply apart from them (not measured over a bus: -).")


def markdown(metrics: list[dict[str, Any]], title: str,
             provenance: Mapping[str, Any] | None = None) -> str:
    """The report text: provenance (if given), pass counts per group, one row per case."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for m in metrics:
        groups.setdefault(m["group"], []).append(m)
    n_pass = sum(m["passed"] for m in metrics)
    head = [provenance_markdown(provenance)] if provenance is not None else []
    lines = [f"# {title}", "", *head, f"{n_pass} of {len(metrics)} cases pass.", "",
             "| group | pass | worst peak dev [mm/s] | worst dev after 0.3 s [mm/s] |",
             "|---|---|---|---|"]
    for g, ms in groups.items():
        peak = max((m["peak_velocity_deviation_mm_s"] or 0.0) for m in ms)
        late = max((m["late_velocity_deviation_mm_s"] or 0.0) for m in ms)
        lines.append(f"| {g} | {sum(m['passed'] for m in ms)}/{len(ms)} | {peak:.1f} | "
                     f"{late:.1f} |")
    lines += ["", ENERGY_NOTE]
    fails = [m for m in metrics if not m["passed"]]
    if fails:
        lines += ["", "## Failing cases", ""]
        for m in fails:
            lines.append(f"- `{m['case']}`: {', '.join(m['fail_reasons'])}"
                         + (f" ({m['error']})" if m["error"] else "")
                         + (f"; HOLD at {m['hold_cause']}" if m.get("hold_cause") else "")
                         + (f"; beyond the accumulator: the request needs "
                            f"{m['accumulator_oil_needed_l']:.3f} L, it held "
                            f"{m['accumulator_oil_held_l']:.3f} L"
                            if m.get("beyond_accumulator") else "")
                         + (f"; rig {m['rig_variant']}" if m.get("rig_variant") else ""))
    cols = COLUMNS + ((("rig_variant", "rig variant"),)
                      if any(m.get("rig_variant") for m in metrics) else ())
    for g, ms in groups.items():
        lines += ["", f"## {g}", "", f"![{g}]({g}.png)", "",
                  "| " + " | ".join(h for _, h in cols) + " |",
                  "|" + "---|" * len(cols)]
        for m in ms:
            lines.append("| " + " | ".join(_fmt(m.get(k)) for k, _ in cols) + " |")
    return "\n".join(lines) + "\n"


#: a force-reversal group with more distinct dF than this is drawn in one panel
MAX_PANELS = 6
#: a group with more cases than this has no legend (it would cover the plot)
MAX_LEGEND = 12


def plot_group(name: str, items: list[tuple[dict[str, Any], dict[str, np.ndarray]]],
               path: Path) -> None:
    """Velocity (top) and force from p_load (bottom) of every case of one group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    force_rev = items[0][0]["kind"] == "force_reversal"
    keys_df = sorted({m["df_kN"] for m, _ in items})
    if force_rev and len(keys_df) <= MAX_PANELS:  # one column per dF, lines per velocity
        keys: list[Any] = keys_df  # (Fig. 4.2)
        col = "df_kN"
        label = "v0 = {v0_mm_s:+.0f} mm/s"
    else:  # one panel, lines per force (Fig. 4.1; a drawn suite's force reversals too)
        keys = [None]
        col = ""
        label = ("v0 = {v0_mm_s:+.0f} mm/s, dF = {df_kN:g} kN" if force_rev
                 else "F = {force_kN:+.0f} kN")
    fig, axes = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 5.2), sharex=True,
                             squeeze=False)
    for j, key in enumerate(keys):
        ax_v, ax_f = axes[0, j], axes[1, j]
        for m, tr in items:
            if col and m[col] != key:
                continue
            (ln,) = ax_v.plot(tr["t"], tr["v"] * 1e3, lw=1.0, label=label.format(**m))
            ax_v.plot(tr["t"], tr["v_case"] * 1e3, lw=0.6, ls="--", color=ln.get_color())
            ax_f.plot(tr["t"], tr["force_pload"] / 1e3, lw=1.0, color=ln.get_color())
            if force_rev:
                ax_f.plot(tr["t"], tr["f_case"] / 1e3, lw=0.6, ls="--", color="k")
        ax_v.set_title(f"{name}" + (f", dF = {key:g} kN" if col else ""), fontsize=9)
        ax_v.set_ylabel("velocity [mm/s]")
        ax_f.set_ylabel("force from p_load [kN]")
        ax_f.set_xlabel("time [s]")
        ax_v.grid(alpha=0.3)
        ax_f.grid(alpha=0.3)
        if len(items) <= MAX_LEGEND:
            ax_v.legend(fontsize=6, loc="best")
    fig.tight_layout()
    _save_fig(fig, path)
    plt.close(fig)


def write_report(out: Path, results: list[tuple[dict[str, Any], dict[str, np.ndarray]]],
                 title: str = "Synthetic suite",
                 provenance: Mapping[str, Any] | None = None) -> Path:
    """Write report.md, summary.json and one PNG per group into ``out``; return report.md.

    ``provenance``: the run's provenance block, written to ``provenance.json`` and the
    report's head.
    """
    out.mkdir(parents=True, exist_ok=True)
    metrics = [m for m, _ in results]
    groups: dict[str, list[tuple[dict[str, Any], dict[str, np.ndarray]]]] = {}
    for m, tr in results:
        groups.setdefault(m["group"], []).append((m, tr))
    for g, items in groups.items():
        plot_group(g, items, out / f"{g}.png")
    write_atomic(out / "summary.json", json.dumps(metrics, indent=1) + "\n")
    if provenance is not None:
        write_atomic(out / "provenance.json", json.dumps(provenance, indent=1) + "\n")
    write_atomic(out / "report.md", markdown(metrics, title, provenance))
    return out / "report.md"
