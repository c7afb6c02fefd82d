"""Shared test configuration."""

from __future__ import annotations

import os

# Compile numba code for a generic x86-64 target in tests, so that the on-disk cache the
# host run writes is valid in the vcan VM too (an emulated CPU with other features would
# otherwise recompile everything under emulation). Benchmarks keep the native target.
os.environ.setdefault("NUMBA_CPU_NAME", "generic")
os.environ.setdefault("NUMBA_CPU_FEATURES", "+64bit")

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=25, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _no_realtime_scheduling_in_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """A daemon run in this process (``eha_ctrl.cli.main``) must not switch the test process
    to SCHED_FIFO: the pool workers it forks later would inherit it and starve the machine.
    Daemons started as processes of their own keep their real-time set-up."""
    monkeypatch.setattr("eha_ctrl.cli.realtime_setup", lambda *a, **k: [])
