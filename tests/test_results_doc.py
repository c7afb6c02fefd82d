"""docs/results.md is what bench/results.py renders from the saved bench outputs."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_results", ROOT / "bench" / "results.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look the module up by name
    spec.loader.exec_module(mod)
    return mod


def _record(name: str, result: dict[str, object]) -> dict[str, object]:
    return {
        "bench": name, "command": f"python bench/{name}.py",
        "started_utc": "2030-01-02T03:04:05+00:00", "wall_s": 12.5, "exit_status": 0,
        "machine": {"cpu": "Test CPU 9000", "cores": 2, "memory_gib": 3.5},
        "load_1min_before": 1.25, "load_1min_after": 2.5, "result": result,
    }


def test_render_from_fixture(tmp_path: Path, results: ModuleType) -> None:
    (tmp_path / "controller.json").write_text(json.dumps(_record(
        "controller", {"p50_us": 15.5, "p99_us": 41.25, "p99_us_per_repeat": [40.0, 42.5],
                       "surprise_key": 7})))
    plant = _record("plant", {"realtime_factor": 81.5,
                              "nrmse_pct": {"p_pist": 0.002, "p_rod": 0.0008}})
    plant["revision"] = "abc1234-dirty"
    plant["python_probe_ms_before"], plant["python_probe_ms_after"] = 9.5, 18.25
    (tmp_path / "plant.json").write_text(json.dumps(plant))
    (tmp_path / "suite.json").write_text(json.dumps(_record(
        "suite", {"passed": 3, "total": 4, "groups": {
            "vr_v+50": {"passed": 2, "total": 2, "worst_peak_dev_mm_s": 16.0,
                        "worst_late_dev_mm_s": 0.9, "power_limited_cases": 0},
            "fr_Q1-Q2": {"passed": 1, "total": 2, "worst_peak_dev_mm_s": 34.0,
                         "worst_peak_dev_small_df_mm_s": 23.9, "worst_late_dev_mm_s": 0.8,
                         "power_limited_cases": 0}}})))
    text = results.render(tmp_path)
    assert "Do not edit by hand" in text and "python bench/results.py" in text
    assert "| p50 [µs] | 15.5 |" in text
    assert "| p99 [µs] | 41.25 |" in text
    assert "| p99 per repeat [µs] | 40 / 42.5 |" in text
    assert "| `surprise_key` | 7 |" in text  # a key without a label still shows
    assert "| NRMSE p_pist vs. reference [% of range] | 0.002 |" in text
    assert "| real-time factor, whole profile compiled [-] | 81.5 |" in text
    assert "| vr_v+50 | 2/2 | 16 |  | 0.9 | 0 |  |" in text
    assert "| fr_Q1-Q2 | 1/2 | 34 | 23.9 | 0.8 | 0 |  |" in text
    assert "2030-01-02T03:04:05+00:00" in text
    assert "Test CPU 9000, 2 cores, 3.5 GiB memory" in text
    assert "1.25 before, 2.5 after" in text
    assert "Python speed probe (`python_probe_ms`, lower is faster): 9.5 ms before, 18.25 ms " \
        "after" in text
    assert text.count("Python speed probe (") == 1  # records without it show none
    assert "`python bench/plant.py` at revision `abc1234-dirty`" in text
    assert "`python bench/controller.py`\n" in text  # no revision recorded: none shown
    assert "Goal: p99 ≤ 50 µs." in text
    for missing in ("closed_loop", "load_cycle", "faults", "diagnose", "bus", "soak", "fuzz"):
        assert (f"Not measured yet in this file: run `python bench/results.py --run {missing}`"
                in text)
    for present in ("controller", "plant", "suite"):
        assert f"--run {present}`" not in text
    # the render depends on the files only
    assert results.render(tmp_path) == text


def test_empty_results_dir_names_every_bench(tmp_path: Path, results: ModuleType) -> None:
    text = results.render(tmp_path)
    for name in results.ORDER:
        assert f"`bench/{name}.py`" in text
        assert f"--run {name}`" in text
    assert "| figure | value |" not in text


def test_last_json(results: ModuleType) -> None:
    assert results.last_json('progress\n{"a": 1}\n\n') == {"a": 1}
    assert results.last_json("no json here\n") is None
    assert results.last_json("[1, 2]\n") is None


def test_repo_doc_matches_saved_outputs(results: ModuleType) -> None:
    doc = ROOT / "docs" / "results.md"
    assert doc.read_text() == results.render(ROOT / "bench" / "results"), (
        "docs/results.md differs from the saved outputs: run `python bench/results.py`")


def test_python_probe_is_a_positive_time(results: ModuleType) -> None:
    ms = results.python_probe_ms()
    assert isinstance(ms, float) and ms > 0.0
