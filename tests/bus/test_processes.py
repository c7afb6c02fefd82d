"""The rig/daemon process launcher: both ready before the body, both reaped after it."""

from __future__ import annotations

import pytest

from eha_ctrl.errors import EhaError
from hil.harness.processes import DAEMON_READY, RIG_READY, rig_and_daemon


def _prints(line: str, rc: int = 0) -> list[str]:
    return ["-c", f"import sys; print({line!r}, flush=True); sys.exit({rc})"]


@pytest.mark.parametrize("daemon_first", [False, True])
def test_both_ready_and_exited(daemon_first: bool) -> None:
    ran = []
    with rig_and_daemon(_prints(RIG_READY), _prints(DAEMON_READY), daemon_first=daemon_first):
        ran.append(True)
    assert ran == [True]


def test_wrong_start_up_line_names_the_process() -> None:
    with pytest.raises(EhaError, match="controller daemon: expected 'controller ready'"):
        with rig_and_daemon(_prints(RIG_READY), _prints("oops")):
            pass


def test_failed_exit_names_the_process() -> None:
    with pytest.raises(EhaError, match="rig process exited with status 3"):
        with rig_and_daemon(_prints(RIG_READY, 3), _prints(DAEMON_READY)):
            pass
