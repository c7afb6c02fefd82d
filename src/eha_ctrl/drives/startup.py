"""The drives' start-up before the control loop: feed frames until every backend is ready.

:func:`start_backends` starts both backends of an I/O edge, reads its buses and feeds the
frames until both are ready, and raises :class:`~eha_ctrl.errors.DriveError` naming the
failed step or the timeout. A backend without a start-up (the own protocol) is ready at
once, so nothing is read for it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import can

from eha_ctrl.drives.base import DriveHost
from eha_ctrl.errors import DriveError


def backends_ready(io: DriveHost) -> tuple[bool, str]:
    """(all backends started, the first start-up error or '')."""
    ok, err = True, ""
    for b in (io.inverter, io.valves):
        e = b.error
        if e and not err:
            err = e
        ok = ok and bool(b.ready)
    return ok, err


def start_backends(io: DriveHost, *, timeout: float = 5.0,
                   now: Callable[[], float] = time.monotonic,
                   clock: Callable[[], float] = time.monotonic) -> list[can.Message]:
    """Run the backends' start-up before the loop: read (``io.reader``: the bus, or the
    machine and the drive bus) and feed frames until every backend is ready; raise
    :class:`DriveError` naming the failed step or the timeout.

    ``now()`` is the time passed to the backends ([s], the loop's clock: ``time.monotonic``
    in real time, a constant 0 in lockstep); ``clock`` bounds the wait (``timeout`` [s]).
    Returns the frames read that no backend took, in order: in lockstep the caller hands
    them to the loop (a host may already have sent the first period's SYNC).
    """
    left_over: list[can.Message] = []
    for b in (io.inverter, io.valves):
        b.start(now())
    t_end = clock() + timeout
    while True:
        io.inverter.poll(now())
        io.valves.poll(now())
        ok, err = backends_ready(io)
        if err:
            raise DriveError(err)
        if ok:
            return left_over
        left = t_end - clock()
        if left <= 0:
            waiting = [type(b).__name__ for b in (io.inverter, io.valves) if not b.ready]
            raise DriveError(f"drive start-up: expected {waiting} ready within {timeout} s, "
                             f"but got no answer (step: {io.inverter.startup_step()})")
        msg = io.reader.recv(timeout=min(0.05, left))
        if msg is not None:
            t = now()
            if not any(b.feed(msg, t) for b in (io.inverter, io.valves)):
                left_over.append(msg)
