"""Drive backends for real buses: a CiA 402 inverter and DBC-mapped valve drivers.

A backend is what :class:`eha_ctrl.loop.BusIO` takes as ``inverter=`` / ``valves=``
factory (python-can's swappable-backend idea): ``feed(msg, now)``, ``feedback(now)``,
``send(cmd, now)``, ``start(now)``, ``stop()``. The ones here add ``ready`` / ``error``
(start-up done / why it failed) and tell which of their frames completes a period in
lockstep: ``feed`` returns the logical input name it stands for (``"INV_Status"``,
``"VALVE_Status"``) instead of ``True``. :class:`DriveBusIO` passes that name on to the
lockstep handler, so ``ControlLoop.on_message_lockstep`` waits for the backend's frames.

- :mod:`.cia402`: CANopen CiA 402 drive (NMT, SDO configuration, power state machine,
  PDOs, heartbeat consumer);
- :mod:`.mapping`: the TOML mapping of the logical valve signals onto a vendor DBC, and
  its validation;
- :mod:`.mapped`: the valve backend driven by such a mapping.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can

from eha_ctrl.drives.cia402 import (
    Cia402Config,
    Cia402Inverter,
    DriveError,
    check_eds,
    cia402_factory,
)
from eha_ctrl.drives.mapped import MappedValves, mapped_factory
from eha_ctrl.drives.mapping import ValveMapping, load_mapping
from eha_ctrl.loop import BusIO

__all__ = [
    "Cia402Config",
    "Cia402Inverter",
    "DriveBusIO",
    "DriveError",
    "MappedValves",
    "ValveMapping",
    "check_eds",
    "cia402_factory",
    "load_mapping",
    "mapped_factory",
    "start_backends",
]


class DriveBusIO(BusIO):
    """:class:`BusIO` whose ``feed`` returns the logical input a backend frame completes."""

    def feed(self, msg: can.Message, now: float) -> str | None:
        for backend in (self.inverter, self.valves):
            got = backend.feed(msg, now)
            if got:
                return got if isinstance(got, str) else "drive"
        return self.rx.on_frame(msg, now)


def backends_ready(io: BusIO) -> tuple[bool, str]:
    """(all backends started, the first start-up error or '')."""
    ok, err = True, ""
    for b in (io.inverter, io.valves):
        e = getattr(b, "error", "")
        if e and not err:
            err = e
        ok = ok and bool(getattr(b, "ready", True))
    return ok, err


def start_backends(io: BusIO, *, timeout: float = 5.0,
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
        for b in (io.inverter, io.valves):
            poll = getattr(b, "poll", None)
            if poll is not None:
                poll(now())
        ok, err = backends_ready(io)
        if err:
            raise DriveError(err)
        if ok:
            return left_over
        left = t_end - clock()
        if left <= 0:
            waiting = [type(b).__name__ for b in (io.inverter, io.valves)
                       if not getattr(b, "ready", True)]
            raise DriveError(f"drive start-up: expected {waiting} ready within {timeout} s, "
                             f"but got no answer (step: {_step_of(io)})")
        msg = io.reader.recv(timeout=min(0.05, left))
        if msg is not None:
            t = now()
            if not any(b.feed(msg, t) for b in (io.inverter, io.valves)):
                left_over.append(msg)


def _step_of(io: Any) -> str:
    su = getattr(io.inverter, "su", None)
    if su is None or su.pos >= len(su.steps):
        return "-"
    return str(su.steps[su.pos].what)
