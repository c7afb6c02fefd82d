"""Run suite cases in-process, in parallel on a process pool, with a progress bar."""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from tqdm import tqdm

from hil.closed_loop import run
from hil.plant import layout as L
from hil.suite.cases import Case, load_suite
from hil.suite.metrics import evaluate

PLOT_DECIMATE = 4  # keep every 4th period for the plots


def run_case(case: Case) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metrics, decimated traces for the plots) of one case."""
    res = run(case.velocity, case.force, case.duration, x0=case.spec.x0)
    return summarise(case, res)


def summarise(case: Case, res: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metrics, decimated plot traces) of one finished run (in-process or from a bus)."""
    met = evaluate(case, res)
    k = PLOT_DECIMATE
    a_p = 3.117e-3
    p_load = res.alg[:, L.A_P_PIST] - 2.099e-3 / a_p * res.alg[:, L.A_P_ROD]
    trace = {
        "t": res.t[::k],
        "v": res.v[::k],
        "v_case": res.v_case[::k],
        "force_pload": (-p_load * a_p)[::k],  # pulling force from p_load [N]
        "f_case": res.f_case[::k],
        "live": res.status_of("live")[::k],
    }
    return met, trace


def _job(args: tuple[str | None, str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    path, name = args
    return run_case(load_suite(path).case(name))


def run_cases(
    cases: Iterable[Case], *, workers: int = 2, path: str | None = None, progress: bool = True
) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Run cases (in order of the input) on ``workers`` processes (1 = in this process)."""
    cases = list(cases)
    if workers <= 1:
        it = tqdm(cases, desc="cases", disable=not progress)
        return [run_case(c) for c in it]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        jobs = [(path, c.name) for c in cases]
        return list(tqdm(pool.map(_job, jobs), total=len(jobs), desc="cases",
                         disable=not progress))


def run_cases_over_bus(
    cases: Iterable[Case], bus: str, workdir: Any, *, progress: bool = True
) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Run cases one after the other over ``bus`` (INTERFACE:CHANNEL) in lockstep, the rig and
    the controller daemon as separate processes; every case's recording stays in workdir."""
    from hil.bus_replay import parse_bus, run_case_over_bus

    iface, channel = parse_bus(bus)
    out = []
    for c in tqdm(list(cases), desc=f"cases over {bus}", disable=not progress):
        out.append(summarise(c, run_case_over_bus(c, iface, channel, workdir)))
    return out
