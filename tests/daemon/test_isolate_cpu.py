"""``isolate_cpu``: the other tasks are moved off the loop's CPU for the run and given their
CPUs back at exit (eha_ctrl.process.isolate_cpu, restore_affinity).

Real processes and real affinities: two child processes, listed in a private copy of the
``/proc`` layout so that no other task of the machine is touched.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from eha_ctrl.cli import DaemonConfig
from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import load
from eha_ctrl.process import isolate_cpu, restore_affinity

CPUS = os.sched_getaffinity(0)
pytestmark = pytest.mark.skipif(len(CPUS) < 2, reason="needs two CPUs to move a task between")


def _child(cpus: set[int] | None = None) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(60)"],
        preexec_fn=(lambda: os.sched_setaffinity(0, cpus)) if cpus is not None else None)


def _proc(tmp_path: Path, pids: list[int]) -> str:
    for pid in pids:
        (tmp_path / str(pid) / "task" / str(pid)).mkdir(parents=True)
    return str(tmp_path)


def test_tasks_leave_the_cpu_and_come_back(tmp_path: Path) -> None:
    cpu = max(CPUS)
    free, pinned = _child(), _child({cpu})  # one may run anywhere, one on that CPU alone
    try:
        gone = 2**22 + 7  # above the kernel's pid limit: a task that has ended
        moved = isolate_cpu(cpu, proc=_proc(tmp_path, [free.pid, pinned.pid, gone]))
        assert set(moved) == {free.pid}
        assert os.sched_getaffinity(free.pid) == CPUS - {cpu}
        assert os.sched_getaffinity(pinned.pid) == {cpu}  # a per-CPU task stays
        assert restore_affinity(moved) == 1
        assert os.sched_getaffinity(free.pid) == CPUS
    finally:
        for p in (free, pinned):
            p.kill()
            p.wait()


def test_a_task_that_ended_meanwhile_is_skipped_on_restore(tmp_path: Path) -> None:
    cpu = max(CPUS)
    child = _child()
    moved = isolate_cpu(cpu, proc=_proc(tmp_path, [child.pid]))
    child.kill()
    child.wait()
    assert restore_affinity(moved) == 0


def test_isolate_cpu_needs_a_cpu() -> None:
    with pytest.raises(ParamError, match="key 'isolate_cpu' .*key 'cpu' >= 0.*cpu = -1"):
        load(DaemonConfig, {"isolate_cpu": True}, source="<test>")
    assert load(DaemonConfig, {"isolate_cpu": True, "cpu": 1}, source="<test>").isolate_cpu
