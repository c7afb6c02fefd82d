"""``busy_poll``: the daemon asks for SCHED_FIFO only where the kernel would not throttle a
polling loop (eha_ctrl.process.polling_priority and rt_throttle; the daemon and the rig take
the same rule).

The kernel files are written to a temporary directory; no scheduling class is changed.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from eha_ctrl import process
from eha_ctrl.cli import DaemonConfig
from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import load
from eha_ctrl.process import rt_throttle


def _kernel(tmp_path: Path, runtime: str, period: str = "1000000") -> Path:
    (tmp_path / "sched_rt_runtime_us").write_text(runtime + "\n")
    (tmp_path / "sched_rt_period_us").write_text(period + "\n")
    return tmp_path


def test_rt_throttle_reads_the_kernel_share(tmp_path: Path) -> None:
    assert rt_throttle(str(_kernel(tmp_path, "950000"))) == (950000, 1000000)
    assert rt_throttle(str(_kernel(tmp_path, "-1"))) is None  # throttling off
    assert rt_throttle(str(tmp_path / "missing")) is None


@pytest.mark.parametrize(("busy_poll", "runtime", "expected"), [
    (False, "950000", 40),  # a sleeping loop: SCHED_FIFO as configured
    (True, "950000", None),  # polling under throttling: a normal task
    (True, "-1", 40),  # polling with throttling off: SCHED_FIFO
])
def test_a_polling_loop_asks_for_fifo_only_without_throttling(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, busy_poll: bool, runtime: str,
    expected: int | None,
) -> None:
    kernel = str(_kernel(tmp_path, runtime))
    monkeypatch.setattr(process, "rt_throttle", lambda: rt_throttle(kernel))
    cfg = load(DaemonConfig, {"busy_poll": busy_poll, "priority": 40}, source="<test>")
    assert process.polling_priority(cfg.priority, cfg.busy_poll) == expected


def test_busy_poll_is_a_boolean_key() -> None:
    with pytest.raises(ParamError, match="key 'busy_poll' .*expected true or false"):
        load(DaemonConfig, {"busy_poll": "yes"}, source="<test>")
