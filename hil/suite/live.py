"""``replay --live``: the suite's cases one after the other, streamed to Foxglove.

Each case runs in this process -- in-process (:func:`hil.harness.closed_loop.run`) or, with
``--bus direct``, in lockstep with direct calls -- and its controller's every period goes
to the live view (:mod:`eha_ctrl.live`, docs/live.md). Step numbers and times run on
across cases: each case starts where the last one ended.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from eha_ctrl.errors import EhaError
from eha_ctrl.observe import LiveQueue, Observation
from hil.suite.cases import Case

__all__ = ["CaseOffset", "run_cases_live"]


class CaseOffset:
    """A sink that shifts every observation by the cases before it (step, time [s])."""

    def __init__(self, queue: LiveQueue) -> None:
        self.queue = queue
        self.step0 = 0
        self.t0 = 0.0
        self._last: Observation | None = None

    def put(self, item: Observation) -> bool:
        obs = item._replace(step=item.step + self.step0, t=item.t + self.t0)
        self._last = obs
        return self.queue.put(obs)

    def next_case(self, period: float = 1e-3) -> None:
        """The next case starts one period after the last observation."""
        if self._last is not None:
            self.step0 = self._last.step + 1
            self.t0 = self._last.t + period


def run_cases_live(cases: list[Case], args: argparse.Namespace,
                   drives: Any = None, plant: Any = None) -> list[tuple[dict[str, Any], Any]]:
    """Run ``cases`` with the live view of ``args`` (``--live-port``, ``--live-mcap``,
    ``--live-queue``); in-process, or ``--bus direct`` (with ``plant``, a
    :class:`hil.harness.direct.PlantSetup`)."""
    from eha_ctrl.live import LiveStream, require_foxglove
    from hil.suite.runner import DIRECT, run_case, run_case_direct, summarise

    require_foxglove()
    if args.bus not in (None, DIRECT):
        raise EhaError(f"--live: expected in-process or --bus direct (over a bus, start the "
                       f"daemon with eha-ctrl run --live), but got --bus {args.bus}")
    queue = LiveQueue(args.live_queue)
    sink = CaseOffset(queue)
    stream = LiveStream(queue, port=args.live_port, mcap=args.live_mcap,
                        name="python -m hil replay").start()
    print(f"replay: live view on {stream.url or '-'}"
          + (f", MCAP {args.live_mcap}" if args.live_mcap else ""), file=sys.stderr)
    out = []
    try:
        for c in cases:
            if args.bus is None:
                out.append(run_case(c, sink=sink))
            else:
                res = run_case_direct(c, Path(args.out), drives, sink=sink, plant=plant)
                out.append(summarise(c, res))
            sink.next_case()
    finally:
        stream.stop()
    print(f"replay: live view sent {stream.sent} periods, dropped {queue.drops}",
          file=sys.stderr)
    return out
