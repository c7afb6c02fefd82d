"""The daemon's commissioning tools around the loop: live view and parameter reload.

:class:`DaemonTools` is set up from ``eha-ctrl run``'s flags before the bus is opened
(``--live`` without foxglove-sdk fails there), attached to the
:class:`~eha_ctrl.loop.ControlLoop` once it exists and closed when the loop ends:

- ``--live [--live-port PORT] [--live-mcap FILE]``: the loop's observer puts every
  period into a :class:`~eha_ctrl.observe.LiveQueue`; :class:`~eha_ctrl.live.LiveStream`
  streams it to Foxglove (docs/live.md);
- SIGHUP: a parameter reload before the next step (:mod:`eha_ctrl.reload`).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path
from typing import Any

from eha_ctrl.errors import EhaError
from eha_ctrl.observe import LiveQueue, StepObserver
from eha_ctrl.reload import ParamReloader
from eha_ctrl.stepper import ControllerStep

__all__ = ["DaemonTools", "add_live_arguments"]

log = logging.getLogger("eha_ctrl")

#: the interpreter's thread switch interval with the live view [s]: the consumer thread
#: gives the loop the interpreter back within this (Python's default is 5 ms)
LIVE_SWITCH_INTERVAL = 1e-4


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """``--live``, ``--live-port``, ``--live-mcap`` and ``--live-queue`` on a parser."""
    p.add_argument("--live", action="store_true",
                   help="stream the loop's internal signals to Foxglove (extra 'live')")
    p.add_argument("--live-port", type=int, default=8765,
                   help="--live: WebSocket port (0: any free one; default 8765)")
    p.add_argument("--live-mcap", type=Path, help="--live: also write the stream to this MCAP")
    p.add_argument("--live-queue", type=int, default=4096,
                   help="--live: observations queued at most before dropping (default 4096)")


class DaemonTools:
    """Live view and reload hooks of one daemon run (see module doc)."""

    def __init__(self, step: ControllerStep, params_path: str, *, live: bool = False,
                 live_port: int | None = 8765, live_mcap: str | Path | None = None,
                 live_queue: int = 4096) -> None:
        """``params_path``: the parameter file a reload reads ('' = the shipped one)."""
        self.step = step
        self.reloader = ParamReloader(step, params_path or None, background=True)
        self.queue: LiveQueue | None = None
        self.stream: Any = None
        self._old_hup: Any = None
        self._old_switch: float | None = None
        if live:
            from eha_ctrl.live import LiveStream, require_foxglove

            require_foxglove()
            if live_port is not None and not 0 <= live_port <= 65535:
                raise EhaError(f"--live-port: expected 0 <= port <= 65535, but got {live_port}")
            if not 1 <= live_queue <= 10_000_000:
                raise EhaError(f"--live-queue: expected 1 <= value <= 1e7, but got {live_queue}")
            self.queue = LiveQueue(live_queue)
            self.stream = LiveStream(self.queue, port=live_port, mcap=live_mcap)

    @classmethod
    def from_args(cls, args: argparse.Namespace, step: ControllerStep,
                  params_path: str) -> DaemonTools:
        """From ``eha-ctrl run``'s flags (absent flags: no live view)."""
        return cls(step, params_path, live=bool(getattr(args, "live", False)),
                   live_port=getattr(args, "live_port", 8765),
                   live_mcap=getattr(args, "live_mcap", None),
                   live_queue=getattr(args, "live_queue", 4096))

    def attach(self, loop: Any) -> None:
        """Hook into ``loop`` (a ControlLoop): observer, reload, SIGHUP; start the stream."""
        loop.between_steps = self.reloader
        try:
            self._old_hup = signal.signal(signal.SIGHUP, self.reloader.request)
        except ValueError:  # not the main thread (an in-process caller): no signal
            self._old_hup = None
        if self.queue is not None:
            self._old_switch = sys.getswitchinterval()
            sys.setswitchinterval(min(self._old_switch, LIVE_SWITCH_INTERVAL))
            self.stream.start()
            loop.observer = StepObserver(self.queue, self.step)
            where = self.stream.url or "-"
            log.info("live view on %s%s", where, f", MCAP {self.stream.mcap_path}"
                     if self.stream.mcap_path is not None else "")

    def close(self) -> None:
        """Stop the stream (what is queued is published first) and restore SIGHUP."""
        if self.stream is not None and self.queue is not None:
            self.stream.stop()
            log.info("live view: %d samples sent, %d dropped", self.stream.sent,
                     self.queue.drops)
        if self._old_switch is not None:
            sys.setswitchinterval(self._old_switch)
            self._old_switch = None
        if self._old_hup is not None:
            signal.signal(signal.SIGHUP, self._old_hup)
            self._old_hup = None
