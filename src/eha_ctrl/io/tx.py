"""Transmit path: encode + E2E-protect + send, periodically where the backend offers it.

Each new value set of a protected message gets the next alive counter. A periodic task
re-sends the last frame unchanged between updates, so receivers see a repeated counter
(no new data) and drop it; a producer that stops updating is therefore detected by the
receiver as stale data and never masked by the periodic task.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import can

from eha_ctrl.io.codec import Codec, Value
from eha_ctrl.io.e2e import E2E


class Transmitter:
    """Builds and sends frames of one DBC on a python-can bus (or anything with ``send``)."""

    def __init__(self, bus: Any, codec: Codec | None = None, e2e: E2E | None = None) -> None:
        self.bus = bus
        self.codec = codec if codec is not None else Codec()
        self.e2e = e2e if e2e is not None else E2E(self.codec)
        self._counter: dict[str, int] = {}
        #: per message name: (frame ID, extended, FD, bit rate switch, E2E-protected)
        self._meta: dict[str, tuple[int, bool, bool, bool, bool]] = {}
        self._tasks: list[PeriodicFrame] = []
        #: called with every frame :meth:`send` puts on the bus (e.g. a source guard that
        #: must tell this node's own frames, echoed by some buses, from another sender's)
        self.on_sent: Callable[[can.Message], None] | None = None

    def _frame_meta(self, name: str) -> tuple[int, bool, bool, bool, bool]:
        """What the frames of message ``name`` carry besides their data, from the DBC."""
        msg = self.codec.message(name)
        brs = True
        if msg.dbc is not None and "CANFD_BRS" in msg.dbc.attributes:
            brs = str(msg.dbc.attributes["CANFD_BRS"].value) == "1"
        meta = (msg.frame_id, bool(msg.is_extended_frame), bool(msg.is_fd),
                bool(msg.is_fd and brs), self.e2e.is_protected(msg.frame_id))
        self._meta[name] = meta
        return meta

    def frame(self, name: str, signals: Mapping[str, Value]) -> can.Message:
        """A frame of message ``name`` from SI ``signals``; protected ones get the next counter."""
        meta = self._meta.get(name)
        if meta is None:
            meta = self._frame_meta(name)
        frame_id, extended, fd, brs, protected = meta
        if protected:
            ctr = self._counter.get(name, -1) + 1
            self._counter[name] = ctr % 16
            data = self.e2e.protect(name, signals, ctr)
        else:
            data = self.codec.encode(name, signals)
        return can.Message(arbitration_id=frame_id, is_extended_id=extended, is_fd=fd,
                           bitrate_switch=brs, data=data)

    def send(
        self, name: str, signals: Mapping[str, Value], timeout: float | None = None
    ) -> can.Message:
        """Build and send one frame now; returns it."""
        m = self.frame(name, signals)
        self.bus.send(m, timeout=timeout)
        if self.on_sent is not None:
            self.on_sent(m)
        return m

    def start_periodic(
        self, name: str, signals: Mapping[str, Value], period: float | None = None
    ) -> PeriodicFrame:
        """Send message ``name`` every ``period`` [s] (default: its DBC cycle time).

        Uses ``bus.send_periodic`` (the kernel's broadcast manager on socketcan, a thread
        elsewhere) and ``modify_data`` on :meth:`PeriodicFrame.update`. A bus without
        periodic support gets a plain send on every update instead.
        """
        if period is None:
            cycle = self.codec.message(name).cycle_time
            period = (cycle or 0) / 1000.0
        if not period or period <= 0:
            raise ValueError(f"tx: {name}: expected a period > 0 s, but got {period!r}")
        first = self.frame(name, signals)
        task = None
        start = getattr(self.bus, "send_periodic", None)
        if start is not None:
            try:
                task = start(first, period, store_task=True)
            except (NotImplementedError, can.CanOperationError):
                task = None
        pf = PeriodicFrame(self, name, period, task)
        if task is None:
            self.bus.send(first)
        self._tasks.append(pf)
        return pf

    def stop_all(self) -> None:
        """Stop every periodic task started here."""
        for t in self._tasks:
            t.stop()
        self._tasks.clear()


class PeriodicFrame:
    """Handle of one periodically sent message."""

    def __init__(self, tx: Transmitter, name: str, period: float, task: Any) -> None:
        self.tx = tx
        self.name = name
        self.period = period  #: [s]
        self.task = task  #: python-can cyclic task, or None for plain sends

    @property
    def is_periodic(self) -> bool:
        """True if the backend sends this message on its own between updates."""
        return self.task is not None

    def update(self, signals: Mapping[str, Value]) -> can.Message:
        """New values: next counter, new CRC; replaces the periodic frame (or sends it once)."""
        m = self.tx.frame(self.name, signals)
        if self.task is not None:
            self.task.modify_data(m)
        else:
            self.tx.bus.send(m)
        return m

    def stop(self) -> None:
        """Stop sending."""
        if self.task is not None:
            self.task.stop()
            self.task = None
