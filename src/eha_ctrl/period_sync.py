"""Real time with the daemon as the period's clock: SYNC, the period's inputs, step.

At every tick (``due += period``) the loop sends ``HOST_Sync`` (ID 0x080, the CANopen
SYNC ID) with the period count; the sensor nodes and drives sample on it and send their
frames. The loop steps as soon as the period's set is in (every stream of
:data:`eha_ctrl.loop.INPUT_FRAMES` received after this SYNC), at the latest at the input
deadline ``deadline * period`` after the SYNC (a late SYNC's: at the period's end). A
stream still missing then keeps its last frame's receive time, so it enters the step with
its true age and the supervisor's freshness rules decide (older than its limit: absent,
HOLD); nothing is filled in.

Frames that arrive between the step and the next tick (a late set) are stored as they
come and count for their age only; the next period's set begins with the next SYNC.
An overrun is a period whose commands went out after the next tick was due; a loop held
up for whole periods skips their ticks (each counted as an overrun) and goes on at the
next one on the same grid, instead of catching up with a burst of SYNCs and steps.
"""

from __future__ import annotations

import gc
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import can
import numpy as np

from eha_ctrl.drives.base import FrameSource

#: input deadline [-, fraction of the period after the tick] by default
DEFAULT_DEADLINE = 0.6
#: frames read past a deadline when they are already waiting
MAX_LATE_FRAMES = 256
#: at most this long [s] is spent reading the frames that waited while the process started
BACKLOG_MAX_S = 0.5


@dataclass
class SyncStats:
    """What the inputs did: steps on the complete set, steps at the deadline, which
    streams were missing then (counts per logical input).

    With the loop's step times kept, its reaction samples (freshest pressure frame received
    -> commands sent) are split as well: ``reaction_on_set_s`` of the steps on the complete
    set (the time the daemon took), ``reaction_at_deadline_s`` of the steps at the deadline
    (mostly the age of a pressure frame that did not come this period: a late sender's)."""

    complete: int = 0
    at_deadline: int = 0
    missing: Counter[str] = field(default_factory=Counter)
    #: the two kinds of overrun: a step whose commands went out after the next tick, and a
    #: tick skipped because the loop was held up for whole periods (e.g. not scheduled)
    late_steps: int = 0
    skipped_ticks: int = 0
    reaction_on_set_s: list[float] = field(default_factory=list)
    reaction_at_deadline_s: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Counts, the share of deadline steps [%], ``missing_NAME`` counts, the overruns by
        kind and the reaction percentiles [us] of both kinds of step."""
        n = max(1, self.complete + self.at_deadline)
        out = {"steps_on_complete_set": self.complete, "steps_at_deadline": self.at_deadline,
               "deadline_step_rate_pct": 100.0 * self.at_deadline / n,
               "overruns_late_step": self.late_steps,
               "overruns_skipped_tick": self.skipped_ticks,
               **{f"missing_{k}": v for k, v in sorted(self.missing.items())}}
        for name, data in (("reaction_on_set", self.reaction_on_set_s),
                           ("reaction_at_deadline", self.reaction_at_deadline_s)):
            if data:
                a = 1e6 * np.asarray(data)
                out[f"{name}_p50_us"] = float(np.percentile(a, 50))
                out[f"{name}_p99_us"] = float(np.percentile(a, 99))
        return out


class _IO(Protocol):
    """What the loop here uses of :class:`eha_ctrl.loop.BusIO`."""

    reader: FrameSource
    overruns: int

    def feed(self, msg: can.Message, now: float) -> str | None: ...

    def send_sync(self, count: int, now: float) -> None: ...


class _Stats(Protocol):
    """What the loop here uses of :class:`eha_ctrl.loop.LoopStats`."""

    overruns: int
    max_lateness_s: float
    reaction_s: list[float]
    inputs: SyncStats | None
    backlog_frames: int


class SyncLoop(Protocol):
    """What the loop here uses of :class:`eha_ctrl.loop.ControlLoop` (which imports this
    module)."""

    @property
    def io(self) -> _IO: ...

    period: float
    clock: Callable[[], float]
    stop_event: threading.Event
    busy_poll: bool

    @property
    def stats(self) -> _Stats: ...

    def _do_step(self, now: float, t_sim: float) -> float: ...


def check_deadline(deadline: float) -> float:
    """``deadline`` [-] as a fraction of the period, 0 < deadline < 1."""
    if not 0.0 < deadline < 1.0:
        raise ValueError(f"input deadline [-, fraction of the period]: expected "
                         f"0 < value < 1, but got {deadline!r}")
    return deadline


def wait_until(loop: SyncLoop, end: float, pending: set[str] | None = None) -> float:
    """Read and feed frames until ``end`` [s, loop clock] or, with ``pending``, until every
    named input has arrived (names are removed as they come); returns the clock then.

    Frames already waiting are read even when ``end`` has passed (at most
    :data:`MAX_LATE_FRAMES`, so a babbling node cannot hold the step back). With
    ``loop.busy_poll`` the reader is polled (``recv(timeout=0)``) until then: the thread
    never sleeps, so it never waits for its own wake-up.
    """
    io = loop.io
    poll = loop.busy_poll
    now = loop.clock()
    late = 0
    while pending is None or pending:
        msg = io.reader.recv(timeout=0.0 if poll else max(0.0, end - now))
        now = loop.clock()
        if msg is None:
            if now >= end:
                break
            continue
        name = io.feed(msg, now)
        if pending is not None and name is not None:
            pending.discard(name)
        if now >= end:
            late += 1
            if late >= MAX_LATE_FRAMES:
                break
    return now


def read_backlog(loop: SyncLoop, max_s: float = BACKLOG_MAX_S) -> int:
    """Feed the frames that are already waiting, before the loop's first tick is set;
    returns how many (at most ``max_s`` [s] of reading, for a bus that never goes quiet).

    Between opening its buses and starting its schedule the process loads its parameters
    and controller; the nodes' frames of that time wait in the socket. Read inside the
    first period they would hold it up by milliseconds (a few hundred frames), and the loop
    would begin with a run of skipped ticks. They are fed as any frame, stamped when read,
    as the first period would have read them (the E2E counters and the stores stay
    continuous); with period_sync the first step then waits for that period's own set.
    """
    io, clock = loop.io, loop.clock
    end = clock() + max_s
    n = 0
    while (msg := io.reader.recv(timeout=0.0)) is not None:
        io.feed(msg, clock())
        n += 1
        if clock() >= end:
            break
    return n


def run_period_sync(loop: SyncLoop, frames: Sequence[str],
                    deadline: float = DEFAULT_DEADLINE, duration: float | None = None) -> None:
    """The loop of the module doc until ``loop.stop_event`` or ``duration`` [s]; ``frames``:
    the logical inputs of one period (:data:`eha_ctrl.loop.INPUT_FRAMES`).

    Garbage collection: the objects that exist when the loop starts (modules, the DBC,
    parameters: most of the process) are moved out of the collector's reach for the run
    (``gc.freeze``; a full collection of them takes tens of milliseconds), and the
    collector runs only right after a step, when the period's commands are out
    (:func:`collect_after_step`), never between a frame's arrival and the step it feeds.
    """
    check_deadline(deadline)
    gc.collect()
    gc.freeze()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        _run(loop, frames, deadline, duration)
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()


def collect_after_step() -> None:
    """The collection the interpreter would have started by now, if any, with its thresholds
    (``gc.get_threshold``): once the objects allocated and not freed outnumber the first, the
    oldest generation whose count of younger collections passed its threshold, else
    generation 0. (The interpreter also puts off the oldest generation until it has grown
    by a quarter; frozen, it holds only what the run allocated, a short scan.)"""
    c0, c1, c2 = gc.get_count()
    t0, t1, t2 = gc.get_threshold()
    if t0 <= 0 or c0 <= t0:
        return
    gc.collect(2 if c2 > t2 else 1 if c1 > t1 else 0)


def _run(loop: SyncLoop, frames: Sequence[str], deadline: float,
         duration: float | None) -> None:
    period = loop.period
    stats = loop.stats
    inputs = stats.inputs = stats.inputs or SyncStats()
    stats.backlog_frames += read_backlog(loop)
    t0 = loop.clock()
    due = t0 + period
    k = 0
    while not loop.stop_event.is_set():
        now = wait_until(loop, due)  # frames of a late set are stored as they come
        stats.max_lateness_s = max(stats.max_lateness_s, now - due)
        if now - due > period:  # whole periods missed: skip their ticks, no burst of SYNCs
            missed = int((now - due) / period)
            due += missed * period
            stats.overruns += missed
            inputs.skipped_ticks += missed
        k += 1
        loop.io.send_sync(k, now)
        pending = set(frames)
        # the deadline after the SYNC, but a late SYNC's never past the period's end
        now = wait_until(loop, min(now + deadline * period, due + period), pending)
        if pending:
            inputs.at_deadline += 1
            inputs.missing.update(pending)
        else:
            inputs.complete += 1
        reactions = len(stats.reaction_s)
        sent = loop._do_step(now, due - t0)
        if len(stats.reaction_s) > reactions:  # the step's reaction, by the kind of step
            (inputs.reaction_at_deadline_s if pending else inputs.reaction_on_set_s).append(
                stats.reaction_s[-1])
        if sent > due + period:  # the commands went out after the next tick was due
            stats.overruns += 1
            inputs.late_steps += 1
            loop.io.overruns = stats.overruns
        collect_after_step()
        due += period
        if duration is not None and due - t0 > duration:
            break
