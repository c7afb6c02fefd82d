"""Measured figures: run the benches, keep their JSON outputs, render ``docs/results.md``.

    .venv/bin/python bench/results.py                      # re-render docs/results.md
    .venv/bin/python bench/results.py --run plant suite    # run those benches, save, re-render
    .venv/bin/python bench/results.py --run all

``--run NAME`` runs ``bench/NAME.py`` as a subprocess with the interpreter running this
script (with the arguments listed in :data:`BENCHES`), takes the JSON object on the last
line of its stdout and saves it to ``bench/results/NAME.json`` together with the date and
time (UTC), the machine (CPU model from ``/proc/cpuinfo``, core count, memory), the 1-min
load average before and after, the exact command, the git revision, the exit status and
the wall time. A
bench whose last line is not a JSON object is reported and nothing is saved for it.

``docs/results.md`` is generated from the saved files alone (no clock, no machine probe),
so rendering the same files gives the same bytes: a test checks that the file in the
repository is what this script renders from ``bench/results/``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "bench" / "results"
DOC = ROOT / "docs" / "results.md"


@dataclass(frozen=True)
class Bench:
    """What a bench measures, how it is run, and how its figures are labelled."""

    title: str
    what: str
    args: tuple[str, ...] = ()
    goal: str = ""
    #: (JSON key, label with unit); dotted keys reach into nested objects
    rows: tuple[tuple[str, str], ...] = field(default_factory=tuple)
    #: keys left out of the table (bulky or repeated in the header)
    skip: tuple[str, ...] = ()


BENCHES: dict[str, Bench] = {
    "suite": Bench(
        "Synthetic suite (in-process)",
        "The 90 cases of `hil/suite/synthetic.toml` (velocity reversals at constant force, "
        "force reversals through each switch), controller and simulated rig in one process "
        "per worker, as `python -m hil replay --suite synthetic` runs them.",
        goal="every case passes: its expected quadrant sequence and no extra switch, settled "
        "within 5 mm/s 0.3 s after the transition (of the power-limited request where the "
        "controller limited it), rest ≥ 50 ms where the valve set changes, pump ports ≥ "
        "1.2 bar abs, no HOLD, and a peak deviation ≤ 25 mm/s for force reversals with "
        "0 < ΔF ≤ 5 kN (`[timing]` of the suite file)",
        rows=(("passed", "cases passed"), ("total", "cases run"),
              ("extra_switches", "extra quadrant switches (sum)"),
              ("extra_switch_cases", "cases with an extra switch"),
              ("rest_ms_min", "shortest rest where expected [ms]"),
              ("rest_ms_max", "longest rest where expected [ms]"),
              ("min_port_pressure_bar", "lowest pump-port pressure [bar abs]"),
              ("workers", "worker processes"), ("wall_s", "wall time of the suite [s]")),
        skip=("groups",),
    ),
    "plant": Bench(
        "Plant speed and accuracy",
        "The 20 s open-loop bench scenario (extend/retract at 50–150 mm/s under up to ±30 kN) "
        "on the compiled plant, against scipy Radau at rtol 1e-9 as the reference; scipy BDF "
        "(rtol 1e-6) on the same model in the same run for the speed ratio.",
        goal="real-time factor ≥ 150 with the worst NRMSE ≤ 0.5 % and the energy balance "
        "within 1 %",
        rows=(("realtime_factor", "real-time factor, whole profile compiled [-]"),
              ("realtime_factor_step_api", "real-time factor, one call per 1 ms period [-]"),
              ("speedup_vs_scipy_bdf", "speed-up over scipy BDF on the same model [-]"),
              ("steps_per_s", "control periods per second [1/s]"),
              ("newton_iterations_per_period", "Newton iterations per period (8 stages) [-]"),
              ("worst_nrmse_pct", "worst NRMSE vs. reference [% of range]"),
              ("energy_balance_pct", "energy balance residual [% of the energy through]"),
              ("nrmse_pct.p_pist", "NRMSE p_pist vs. reference [% of range]"),
              ("nrmse_pct.p_rod", "NRMSE p_rod [%]"),
              ("nrmse_pct.p_A", "NRMSE p_A [%]"),
              ("nrmse_pct.p_B", "NRMSE p_B [%]"),
              ("nrmse_pct.p_acc", "NRMSE p_acc [%]"),
              ("nrmse_pct.position", "NRMSE position [%]"),
              ("nrmse_pct.velocity", "NRMSE velocity [%]"),
              ("nrmse_pct.motor_speed", "NRMSE motor speed [%]"),
              ("bdf_worst_nrmse_pct", "worst NRMSE of scipy BDF vs. reference [%]"),
              ("bdf_wall_s", "wall time of the scipy BDF run [s]"),
              ("reference_wall_s", "wall time of the reference run [s]"),
              ("simulated_s", "simulated time [s]"),
              ("period_s", "command period [s]"),
              ("load_average_1min", "load average (1 min) at the end [-]")),
        skip=("bdf_rtol", "reference_rtol", "goal_realtime_factor"),
    ),
    "controller": Bench(
        "Controller step time",
        "CPU time (thread time) of the composed controller step on the recorded inputs of "
        "two closed-loop suite runs, three repeats.",
        goal="p99 ≤ 50 µs",
        rows=(("p50_us", "p50 [µs]"), ("p99_us", "p99 [µs]"), ("max_us", "max [µs]"),
              ("mean_us", "mean [µs]"), ("p99_us_per_repeat", "p99 per repeat [µs]"),
              ("p99_us_not_preempted", "p99 of the steps not preempted [µs]"),
              ("steps", "steps timed"), ("steps_not_preempted", "steps not preempted"),
              ("goal_p99_us", "goal p99 [µs]"),
              ("load_average_1min", "load average seen by the bench (1 min)")),
    ),
    "closed_loop": Bench(
        "Closed loop in one process",
        "Controller + simulated rig at 1 kHz on three suite cases after a warm-up.",
        goal="real-time factor ≥ 30 (controller in Python, one step per period)",
        rows=(("realtime_factor", "real-time factor (simulated / CPU time) [-]"),
              ("realtime_factor_wall", "real-time factor (simulated / wall time) [-]"),
              ("period_cpu_us", "CPU time per period, instrumented run [µs]"),
              ("controller_us", "of which the controller step [µs]"),
              ("plant_us", "of which the plant step [µs]"),
              ("harness_us", "of which the harness [µs]"),
              ("simulated_s", "simulated time [s]"), ("cpu_s", "CPU time [s]"),
              ("wall_s", "wall time [s]"), ("goal", "goal real-time factor [-]"),
              ("load_average_1min", "load average seen by the bench (1 min)")),
    ),
    "load_cycle": Bench(
        "Load cycle and efficiency map",
        "The 55 s 1.8 t dig-and-dump arm cycle in the closed loop with the outer position "
        "loop, and the quasi-stationary efficiency map per quadrant.",
        goal="RMSE ≤ 10 mm, delay ≤ 60 ms, peak efficiency ≥ 70 % in Q1, Q3 and Q4",
        rows=(("mode", "loop"), ("rmse_mm", "position RMSE [mm]"),
              ("itae", "ITAE [m·s²]"),
              ("delay_ms", "delay velocity request → rod velocity [ms]"),
              ("delay_speed_ms", "delay velocity request → motor speed [ms]"),
              ("delay_reference_ms", "delay position reference → position [ms]"),
              ("eff_peak_pct.Q1", "peak efficiency Q1 [%]"),
              ("eff_peak_pct.Q2", "peak efficiency Q2 [%]"),
              ("eff_peak_pct.Q3", "peak efficiency Q3 [%]"),
              ("eff_peak_pct.Q4", "peak efficiency Q4 [%]"),
              ("cycle_eta1_pct", "cycle η1 [%]"), ("cycle_eta2_pct", "cycle η2 [%]"),
              ("cycle_dr", "cycle dissipation ratio DR [-]"),
              ("peak_power_kW", "peak electric power [kW]"),
              ("events", "controller events"), ("holds", "HOLDs"),
              ("wall_cycle_s", "wall time of the cycle [s]")),
    ),
    "faults": Bench(
        "Fault matrix",
        "Every injected fault with 45 kN on the rod: detection, HOLD, load held, pressures, "
        "return to service after the host's reset.",
        goal="every fault held and recovered (a failing scenario makes the bench exit 1)",
        rows=(("faults_total", "scenarios"), ("faults_held", "held"),
              ("faults_passed", "passed"), ("max_drift_mm", "largest drift over 5 s [mm]"),
              ("max_detect_periods", "largest detection → HOLD [periods]"),
              ("kill_timeout_periods", "controller killed → drives safe [periods]"),
              ("max_p_bar", "highest pressure [bar]"),
              ("spoof_sent", "spoofed or replayed frames sent"),
              ("spoof_rejected_pct", "of those rejected [%]"),
              ("spoof_plain_e2e_accepted_pct", "accepted by counter + CRC alone [%]"),
              ("gaps", "documented gaps"), ("failed", "failed"),
              ("wall_s", "wall time [s]")),
    ),
    "diagnose": Bench(
        "Diagnosis",
        "A full diagnosis of the real EMPS recording (calibrated nominal model, every "
        "effect, up to three combined, 2 workers) and of a 20 s synthetic rig recording "
        "whose Coulomb friction is 300 N above the model's (the evaluation set is run "
        "apart: `python bench/diagnose.py --evaluation-only`).",
        args=("--no-evaluation",),
        goal="rig diagnosis of a 20 s recording ≤ 120 s, EMPS ≤ 5 s, the same answers",
    ),
    "bus": Bench(
        "Bus I/O",
        "Decode cost, worst-case bus load of the default set-up, and with `--udp --loop 10` "
        "the daemon and the rig as real-time processes over udp_multicast in a private "
        "network namespace (needs root).",
        args=("--udp", "--loop", "10"),
    ),
    "soak": Bench(
        "Soak",
        "Daemon and rig in real time over udp_multicast (private network namespace, needs "
        "root) for 10 min, a slow extend/retract under 20 kN.",
        goal="RSS growth ≤ 1 % after the warm-up; overruns of the last third ≤ 1.25 × those "
        "of the middle third + 5",
    ),
    "generalise": Bench(
        "Off the grid: the randomised suite",
        "Cases drawn anywhere in the operating range (`python -m hil replay --suite random`) "
        "with an evaluation seed no tuning uses, on the nominal rig and with a rig variant per "
        "case (`--rig-spread`: leakage x0.5-3, bulk modulus 0.6-1.5 GPa, friction and mass "
        "x0.5-2, valve time constants x0.7-1.5, precharge ±25 %, speed-loop gains x0.7-1.3); "
        "the controller at its nominal parameters.",
        args=("--n", "200", "--seeds", "1001,1002,1003"),
        goal="3 evaluation seeds x 200 cases: ≥ 99 % pass on the nominal rig, ≥ 97 % with the "
        "spread, 0 cases with extra switches, every HOLD named with its cause",
        rows=(("random_pass_pct", "cases passed, nominal rig [%]"),
              ("random_spread_pass_pct", "cases passed, rig spread [%]"),
              ("extra_switch_cases.nominal", "cases with an extra switch, nominal rig"),
              ("extra_switch_cases.spread", "cases with an extra switch, rig spread"),
              ("worst_force_reversal_peak_mm_s.nominal",
               "worst force-reversal peak, 0 < dF ≤ 5 kN, nominal [mm/s]"),
              ("worst_force_reversal_peak_mm_s.spread",
               "worst force-reversal peak, 0 < dF ≤ 5 kN, spread [mm/s]"),
              ("seeds", "seeds"), ("n", "cases per seed and rig set"),
              ("wall_s", "wall time [s]")),
        skip=("failed", "hold_cases", "load_avg_1min"),
    ),
    "fuzz": Bench(
        "Fuzzing",
        "10^5 generated inputs per target: frame decoding, the E2E check, rig, controller "
        "and daemon configuration, CAN logs and recordings.",
        goal="0 findings (an exception other than the documented error types is a finding)",
    ),
}

ORDER = ("suite", "generalise", "plant", "controller", "closed_loop", "load_cycle", "faults",
         "diagnose", "bus", "soak", "fuzz")


# ---------------------------------------------------------------------------- running


def machine() -> dict[str, Any]:
    """CPU model, core count and memory of this machine (Linux; blanks elsewhere)."""
    cpu = ""
    mem_gib: float | None = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_gib = round(int(line.split()[1]) / 2**20, 1)
                break
    except (OSError, ValueError, IndexError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem_gib}


def revision() -> str:
    """The checked-out commit, with ``-dirty`` if the working tree differs ("" without git)."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def python_probe_ms() -> float:
    """Best of five runs of a fixed pure-Python workload [ms] (tuples, unpacking, float
    arithmetic, calls, as in the controller step): the machine's speed for interpreted
    code at that moment. On a shared virtual machine it moves by up to 2x between minutes
    with no load of one's own, and a bench's absolute times move with it."""
    def work() -> float:
        acc = 0.0
        for i in range(20000):
            a, b, c = (i * 0.5, i + 1.0, -float(i))
            acc += max(a, b) - min(b, c) * 1e-3
        return acc

    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - t0)
    return round(best * 1e3, 2)


def _load() -> float | None:
    return round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None


def last_json(stdout: str) -> dict[str, Any] | None:
    """The JSON object on the last non-empty line of ``stdout``, or None."""
    lines = [ln for ln in stdout.splitlines() if ln.strip()]
    if not lines:
        return None
    try:
        obj = json.loads(lines[-1])
    except json.JSONDecodeError:
        return None
    return obj if isinstance(obj, dict) else None


def run_bench(name: str, results_dir: Path = RESULTS_DIR) -> Path:
    """Run ``bench/NAME.py``, save its JSON with the run's context; return the saved file."""
    bench = BENCHES[name]
    script = ROOT / "bench" / f"{name}.py"
    cmd = [sys.executable, str(script), *bench.args]
    shown = " ".join(["python", f"bench/{name}.py", *bench.args])
    started = _dt.datetime.now(_dt.UTC).replace(microsecond=0)
    load0, probe0 = _load(), python_probe_ms()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    load1, probe1 = _load(), python_probe_ms()
    result = last_json(proc.stdout)
    if result is None:
        tail = proc.stdout.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"bench/{name}.py: expected a JSON object on the last stdout line, "
                           f"but got {tail[0][:200]!r} (exit {proc.returncode})")
    record = {
        "bench": name,
        "command": shown,
        "revision": revision(),
        "started_utc": started.isoformat(),
        "wall_s": round(wall, 1),
        "exit_status": proc.returncode,
        "machine": machine(),
        "load_1min_before": load0,
        "load_1min_after": load1,
        "python_probe_ms_before": probe0,
        "python_probe_ms_after": probe1,
        "result": result,
    }
    results_dir.mkdir(parents=True, exist_ok=True)
    out = results_dir / f"{name}.json"
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n")
    os.replace(tmp, out)
    return out


# -------------------------------------------------------------------------- rendering


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(obj, dict) or part not in obj:
            return _MISSING
        obj = obj[part]
    return obj


_MISSING = object()


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:g}" if abs(x) < 1e6 else f"{x:.0f}"
    if isinstance(x, list):
        return " / ".join(_fmt(v) for v in x) if x else "none"
    if isinstance(x, dict):
        return "; ".join(f"{k}: {_fmt(v)}" for k, v in x.items()) if x else "none"
    return str(x).replace("|", "\\|").replace("\n", " ")


def _leaves(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted key, value) of every non-object value, in the JSON's order."""
    if isinstance(obj, dict) and obj:
        out: list[tuple[str, Any]] = []
        for k, v in obj.items():
            out += _leaves(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    return [(prefix, obj)]


def _covered(key: str, used: set[str]) -> bool:
    return any(key == u or key.startswith(u + ".") for u in used)


def _figures_table(bench: Bench, result: dict[str, Any]) -> list[str]:
    lines = ["| figure | value |", "|---|---|"]
    used: set[str] = set(bench.skip)
    for key, label in bench.rows:
        val = _get(result, key)
        if val is _MISSING:
            continue
        used.add(key)
        lines.append(f"| {label} | {_fmt(val)} |")
    for key, val in _leaves(result):
        if not _covered(key, used):
            lines.append(f"| `{key}` | {_fmt(val)} |")
    return lines


def _suite_groups(result: dict[str, Any]) -> list[str]:
    groups = result.get("groups")
    if not isinstance(groups, dict) or not groups:
        return []
    lines = ["", "| group | pass | worst peak dev [mm/s] | worst peak dev at 0 < ΔF ≤ 5 kN "
             "[mm/s] | worst dev after 0.3 s [mm/s] | power-limited cases | worst dev after "
             "0.3 s from the limited request [mm/s] |", "|---|---|---|---|---|---|---|"]
    for g, row in groups.items():
        cells = [f"{_fmt(row.get('passed'))}/{_fmt(row.get('total'))}",
                 _fmt(row.get("worst_peak_dev_mm_s")),
                 _fmt(row["worst_peak_dev_small_df_mm_s"])
                 if "worst_peak_dev_small_df_mm_s" in row else "",
                 _fmt(row.get("worst_late_dev_mm_s")),
                 _fmt(row.get("power_limited_cases")),
                 _fmt(row["worst_late_dev_limited_mm_s"])
                 if "worst_late_dev_limited_mm_s" in row else ""]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    return lines


def _context(rec: dict[str, Any]) -> list[str]:
    m = rec.get("machine") or {}
    mem = m.get("memory_gib")
    mach = ", ".join(x for x in (m.get("cpu") or "CPU unknown",
                                 f"{m.get('cores')} cores" if m.get("cores") else "",
                                 f"{mem:g} GiB memory" if mem is not None else "") if x)
    status = rec.get("exit_status")
    return [
        f"- measured: {rec.get('started_utc', '?')} (UTC), wall time {_fmt(rec.get('wall_s'))} s"
        + (f", exit status {status}" if status not in (0, None) else ""),
        f"- machine: {mach}",
        f"- load average (1 min): {_fmt(rec.get('load_1min_before'))} before, "
        f"{_fmt(rec.get('load_1min_after'))} after",
        *([f"- Python speed probe (`python_probe_ms`, lower is faster): "
           f"{_fmt(rec.get('python_probe_ms_before'))} ms before, "
           f"{_fmt(rec.get('python_probe_ms_after'))} ms after"]
          if rec.get("python_probe_ms_before") is not None else []),
        f"- command: `{rec.get('command', '?')}`"
        + (f" at revision `{rec['revision']}`" if rec.get("revision") else ""),
    ]


def render(results_dir: Path = RESULTS_DIR) -> str:
    """The text of docs/results.md from the JSON files in ``results_dir``."""
    lines = [
        "# Measured figures",
        "",
        "<!-- Generated by bench/results.py from bench/results/*.json. Do not edit by hand. -->",
        "",
        "This file is generated from the saved outputs of the benches in `bench/results/`; "
        "do not edit it by hand. Re-render it with `python bench/results.py`; measure "
        "again with `python bench/results.py --run NAME [NAME ...]` or `--run all` "
        "(each bench then runs as `python bench/NAME.py`, and its JSON, the date, the "
        "machine, the load average and the command are saved beside it).",
        "",
        "Loads are the 1-minute load average of the whole machine before and after the "
        "run; on a shared machine, timings follow that load. The Python speed probe is the "
        "best of five runs of a fixed pure-Python workload just before and after the bench: "
        "a shared virtual machine can run the same interpreted code up to 2x slower for "
        "minutes with no load of its own, and the probe shows in which state a figure was "
        "taken.",
    ]
    for name in ORDER:
        bench = BENCHES[name]
        lines += ["", f"## {bench.title} (`bench/{name}.py`)", "", bench.what]
        if bench.goal:
            lines += ["", f"Goal: {bench.goal}."]
        path = results_dir / f"{name}.json"
        if not path.is_file():
            lines += ["", f"Not measured yet in this file: run "
                      f"`python bench/results.py --run {name}`."]
            continue
        rec = json.loads(path.read_text())
        result = rec.get("result", {})
        lines += [""] + _context(rec) + [""] + _figures_table(bench, result)
        if name == "suite":
            lines += _suite_groups(result)
    return "\n".join(lines) + "\n"


def write_doc(results_dir: Path = RESULTS_DIR, doc: Path = DOC) -> Path:
    """Render and write ``doc`` atomically; return it."""
    doc.parent.mkdir(parents=True, exist_ok=True)
    tmp = doc.with_suffix(".md.tmp")
    tmp.write_text(render(results_dir))
    os.replace(tmp, doc)
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", nargs="+", metavar="NAME",
                    help=f"benches to run first ({', '.join(ORDER)}, or all)")
    args = ap.parse_args(argv)
    failed = 0
    if args.run:
        names = list(ORDER) if args.run == ["all"] else args.run
        unknown = [n for n in names if n not in BENCHES]
        if unknown:
            print(f"results.py: expected bench names from {', '.join(ORDER)} or all, but got "
                  f"{', '.join(unknown)}", file=sys.stderr)
            return 2
        for n in names:
            print(f"results.py: running bench/{n}.py ...", file=sys.stderr, flush=True)
            try:
                saved = run_bench(n)
            except RuntimeError as exc:
                print(f"results.py: {exc}", file=sys.stderr)
                failed += 1
                continue
            print(f"results.py: saved {saved.relative_to(ROOT)}", file=sys.stderr, flush=True)
    doc = write_doc()
    print(f"results.py: wrote {doc.relative_to(ROOT)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
