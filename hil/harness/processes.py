"""The launcher of the rig and controller-daemon processes: start, await "ready", reap.

Every harness that runs the rig (``python -m hil rig``) or the daemon (``eha-ctrl run``) as a
process of its own starts it with :func:`spawn`, waits for its start-up line with
:func:`await_ready` and, for a run of both to their end, uses :func:`rig_and_daemon`.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import IO

from eha_ctrl.errors import EhaError

RIG_READY = "rig ready"
DAEMON_READY = "controller ready"
#: how long a process may take to exit after its last period [s]
EXIT_TIMEOUT = 120.0


def spawn(args: Sequence[str], stderr: int | IO[str] | None = None) -> subprocess.Popen[str]:
    """``python ARGS`` with this interpreter, its stdout a text pipe (stderr: ``stderr``,
    default inherited)."""
    return subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE, stderr=stderr,
                            text=True)


def await_ready(proc: subprocess.Popen[str], word: str, what: str,
                stderr: IO[str] | None = None) -> None:
    """Wait for ``proc``'s first line; anything but ``word`` kills it and raises (with the
    last lines of ``stderr``, a file ``proc`` writes to, if given)."""
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    if line != word:
        proc.kill()
        rc = proc.wait(timeout=30)
        tail = ""
        if stderr is not None:
            stderr.seek(0)
            tail = "; stderr: " + (" | ".join(ln.rstrip() for ln in stderr.readlines()[-5:])
                                   or "-")
        raise EhaError(f"{what}: expected {word!r} on start-up, but got {line!r} "
                       f"(exit {rc}{tail})")


@contextmanager
def rig_and_daemon(rig_args: Sequence[str], daemon_args: Sequence[str], *,
                   daemon_first: bool = False) -> Iterator[None]:
    """Run the rig (``python RIG_ARGS``) and the daemon (``python DAEMON_ARGS``) around the
    body: both started (the daemon first if ``daemon_first``) and ready before it, both
    exited with status 0 after it (else :class:`EhaError`); killed if still running when
    the body or the wait fails."""
    procs: list[subprocess.Popen[str]] = []
    try:
        if daemon_first:
            ctl = spawn(daemon_args)
            procs.append(ctl)
            rig = spawn(rig_args)
            procs.insert(0, rig)
        else:
            rig = spawn(rig_args)
            procs.append(rig)
            ctl = spawn(daemon_args)
            procs.append(ctl)
        await_ready(rig, RIG_READY, "rig process")
        await_ready(ctl, DAEMON_READY, "controller daemon")
        yield
        for p, what in ((rig, "rig process"), (ctl, "controller daemon")):
            rc = p.wait(timeout=EXIT_TIMEOUT)
            if rc != 0:
                raise EhaError(f"{what} exited with status {rc}")
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
