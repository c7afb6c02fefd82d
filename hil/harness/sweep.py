"""Map a function over a grid of cases, in parallel, with a progress bar.

On this machine by default (a process pool with one worker per core), or on a Dask
distributed cluster when a scheduler address is given::

    results = sweep(run_point, cases)                            # local processes
    results = sweep(run_point, cases, scheduler="tcp://host:8786")  # a Dask cluster

``func`` must be importable by the workers (a module-level function) and the cases and
results picklable. Results come back in the order of ``cases``, whichever backend ran
them; an exception in a case is raised again here with the case's index.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from tqdm import tqdm

from eha_ctrl.errors import EhaError

__all__ = ["SweepError", "grid", "sweep"]

C = TypeVar("C")
R = TypeVar("R")


class SweepError(EhaError, RuntimeError):
    """A case of a sweep failed (its index and the cause are named)."""


def grid(**axes: Sequence[Any]) -> list[dict[str, Any]]:
    """All combinations of the named axes, the last axis varying fastest.

    >>> grid(v=[0.1, 0.2], F=[1e3])
    [{'v': 0.1, 'F': 1000.0}, {'v': 0.2, 'F': 1000.0}]
    """
    names = list(axes)
    for n, vals in axes.items():
        if len(vals) == 0:
            raise ValueError(f"axis {n!r}: expected at least one value, but got none")
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes.values())]


def _local(func: Callable[[C], R], cases: list[C], workers: int, bar: tqdm) -> list[R]:
    out: list[Any] = [None] * len(cases)
    if workers == 1:
        for i, c in enumerate(cases):
            out[i] = _call(func, c, i)
            bar.update()
        return out
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = {pool.submit(func, c): i for i, c in enumerate(cases)}
        for f in as_completed(futs):
            i = futs[f]
            out[i] = _result(f, i)
            bar.update()
    return out


def _call(func: Callable[[C], R], case: C, i: int) -> R:
    try:
        return func(case)
    except Exception as exc:
        raise SweepError(f"case {i}: expected a result, but it raised {exc!r}") from exc


def _result(f: Any, i: int) -> Any:
    try:
        return f.result()
    except Exception as exc:
        raise SweepError(f"case {i}: expected a result, but it raised {exc!r}") from exc


def _dask(func: Callable[[C], R], cases: list[C], scheduler: str, bar: tqdm) -> list[R]:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SweepError(f"scheduler {scheduler!r}: expected dask[distributed] installed, "
                         f"but got {exc}") from None
    with Client(scheduler) as client:
        futs = client.map(func, cases, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        out: list[Any] = [None] * len(cases)
        for f in dask_completed(futs):
            i = index[f.key]
            out[i] = _result(f, i)
            bar.update()
    return out


def sweep(
    func: Callable[[C], R],
    cases: Iterable[C],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    desc: str = "sweep",
) -> list[R]:
    """``[func(c) for c in cases]``, computed in parallel, in the order of ``cases``.

    Parameters
    ----------
    scheduler:
        Address of a Dask distributed scheduler (``"tcp://host:8786"``); None runs on a
        local process pool.
    workers:
        Local worker processes; None means one per CPU core (``os.cpu_count()``), 1 runs
        in this process. Ignored with a scheduler (the cluster has its own workers).
    progress:
        Show a tqdm progress bar on stderr.
    """
    items = list(cases)
    if scheduler is not None and workers is not None:
        raise ValueError("give either scheduler= or workers=, not both")
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if n_workers < 1:
        raise ValueError(f"workers: expected >= 1, but got {n_workers}")
    with tqdm(total=len(items), desc=desc, disable=not progress, leave=False) as bar:
        if scheduler is not None:
            return _dask(func, items, scheduler, bar)
        return _local(func, items, min(n_workers, max(len(items), 1)), bar)


def as_table(rows: Iterable[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """Column view of a list of result dicts (all with the same keys)."""
    rows = list(rows)
    if not rows:
        return {}
    keys = list(rows[0])
    return {k: [r[k] for r in rows] for k in keys}
