"""Receive path: frame → E2E check → decode → range check → store, with drop counters.

The caller reads frames from the bus and passes each with its receive time ``t_rx``
[s, caller's monotonic clock], so this stays testable without a clock.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import can

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E, E2EReceiver, Verdict
from eha_ctrl.io.guard import RequestGuard
from eha_ctrl.io.store import RxStore


class Receiver:
    """Feeds received frames into an :class:`RxStore`, dropping what must not be used.

    ``drops`` counts reasons over all frames: the :class:`Verdict` values ``crc``, ``repeat``,
    ``jump``, ``length``, plus ``unknown_id`` (not in the DBC), ``error_frame``, ``remote``
    and ``range`` (signals outside the DBC range, made absent; counted per signal).

    ``guard``: a :class:`~eha_ctrl.io.guard.RequestGuard`; its messages are then held until
    :meth:`end_period` (call it once per control period, before reading the store) and used
    only if the period had one valid frame of each; frames with the controller's own IDs
    are counted as ``impersonation`` and dropped.
    """

    def __init__(
        self,
        codec: Codec | None = None,
        e2e: E2E | None = None,
        store: RxStore | None = None,
        guard: RequestGuard | None = None,
    ) -> None:
        self.codec = codec if codec is not None else Codec()
        self.e2e = E2EReceiver(e2e if e2e is not None else E2E(self.codec))
        self.store = store if store is not None else RxStore()
        self.guard = guard
        self.drops: Counter[str] = Counter()
        self.accepted: Counter[str] = Counter()
        self._known: set[int] = set()  # frame IDs the codec knows (looked up once)

    def on_frame(self, msg: can.Message, t_rx: float) -> str | None:
        """Handle one frame; returns the message name if it was stored, else None."""
        if msg.is_error_frame:
            self.drops["error_frame"] += 1
            return None
        if msg.is_remote_frame:
            self.drops["remote"] += 1
            return None
        if msg.arbitration_id not in self._known:
            try:
                self.codec.message(msg.arbitration_id)
            except ProtocolError:
                self.drops["unknown_id"] += 1
                return None
            self._known.add(msg.arbitration_id)
        g = self.guard
        if g is not None and msg.arbitration_id in g.own:
            if g.is_echo(msg):  # our own frame, echoed by the bus
                self.drops["own_echo"] += 1
                return None
            self.drops["impersonation"] += 1
            g.impersonation()
            return None
        verdict = self.e2e.accept(msg.arbitration_id, msg.data)
        if g is not None and msg.arbitration_id in g.ids:
            name = g.ids[msg.arbitration_id]
            g.saw(name, msg, t_rx, verdict)
            if verdict != Verdict.OK:
                self.drops[verdict.value] += 1
                return None
            return name
        if verdict not in (Verdict.OK, Verdict.UNPROTECTED):
            self.drops[verdict.value] += 1
            return None
        return self._store(msg, t_rx)

    def end_period(self) -> None:
        """Close the control period for the guard (nothing to do without one)."""
        if self.guard is None:
            return
        frames, absent = self.guard.end_period()
        for msg, t_rx in frames.values():
            self._store(msg, t_rx)
        if absent:
            self.store.invalidate(absent)

    def _store(self, msg: can.Message, t_rx: float) -> str | None:
        try:
            name, values = self.codec.decode(msg.arbitration_id, msg.data)
        except ProtocolError:
            self.drops[Verdict.LENGTH.value] += 1
            return None
        ranges = self.codec.ranges(msg.arbitration_id)
        if ranges is not None:  # Codec.in_range's limits, per signal of the message
            bad = [k for k, lo, hi in ranges if not lo <= values[k] <= hi]
        else:
            bad = [k for k, v in values.items() if not self.codec.in_range(k, v)]
        if bad:
            self.drops["range"] += len(bad)
            self.store.invalidate(bad)
            for k in bad:
                del values[k]
        self.store.put(values, t_rx)
        self.accepted[name] += 1
        return name

    def drain(self, bus: can.BusABC, clock: Callable[[], float], max_frames: int = 256) -> int:
        """Read every frame already waiting on ``bus`` (no blocking); returns how many.

        Each frame is stamped with ``clock()`` [s] when ``recv`` returns it; pass the loop's
        monotonic clock (or a lockstep clock). At most ``max_frames`` per call, so a babbling
        node cannot starve the control step.
        """
        n = 0
        while n < max_frames:
            msg = bus.recv(timeout=0.0)
            if msg is None:
                break
            self.on_frame(msg, clock())
            n += 1
        return n

    def dropped(self) -> dict[str, int]:
        """Frames dropped per E2E reason since start: ``crc``, ``repeat``, ``jump``, ``length``."""
        return {k: self.drops[k] for k in ("crc", "repeat", "jump", "length")}
