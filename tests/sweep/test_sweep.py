"""The sweep API: local process pool and a Dask distributed cluster give the same results."""

from __future__ import annotations

import pytest

from hil.harness.sweep import SweepError, grid, sweep


def square_plus(case: dict[str, float]) -> float:
    return case["a"] ** 2 + case["b"]


def fails_on_three(case: int) -> int:
    if case == 3:
        raise ValueError("three")
    return case


def efficiency_case(case: dict[str, object]) -> dict[str, float]:
    """A real (short) plant run: one efficiency-map point."""
    from hil.cycles.effmap import run_point

    return run_point(case)  # type: ignore[arg-type]


def test_grid_and_order() -> None:
    cases = grid(a=[1.0, 2.0, 3.0], b=[0.5, 1.5])
    assert len(cases) == 6 and cases[1] == {"a": 1.0, "b": 1.5}
    local = sweep(square_plus, cases, workers=2, progress=False)
    assert local == [square_plus(c) for c in cases]
    with pytest.raises(ValueError, match="axis 'b'"):
        grid(a=[1], b=[])


def test_a_failing_case_is_named() -> None:
    with pytest.raises(SweepError, match="case 3"):
        sweep(fails_on_three, range(5), workers=2, progress=False)
    with pytest.raises(SweepError, match="case 3"):
        sweep(fails_on_three, range(5), workers=1, progress=False)


def test_dask_cluster_gives_the_process_pool_results() -> None:
    distributed = pytest.importorskip("dask.distributed")
    from hil.cycles.effmap import map_cases

    cases = map_cases(speeds=(0.05, 0.1), forces=(10e3,), quadrants=("Q1", "Q4"), driver="open")
    local = sweep(efficiency_case, cases, workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = sweep(efficiency_case, cases, scheduler=cluster.scheduler_address,
                       progress=False)
    assert remote == local
    assert all(0.3 < r["eta"] < 1.0 for r in local)
