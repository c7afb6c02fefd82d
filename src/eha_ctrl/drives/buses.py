"""Two buses read as one: the machine bus (the project's CAN FD frames) and a drive bus.

Mobile machinery typically gives the drives a classic CAN bus of their own (CANopen,
J1939) beside the machine's bus. A node on both reads them through :class:`MergedReader`,
which hands out the frames of all its buses in the order the kernel received them, so a
frame never overtakes one it was caused by on the other bus:

- every :meth:`MergedReader.recv` first *drains* every bus (non-blocking) into a buffer;
- a buffered frame is handed out only after one more complete drain of every bus has
  followed its capture (a frame that caused it arrived on its bus before it did, so that
  later drain has it), and always the buffered frame with the smallest receive timestamp.

With SocketCAN the timestamps are the kernel's, one clock for all interfaces. Lockstep
relies on this order: the controller must see ``HOST_Sync`` before the drive feedback it
triggers, the rig the drive commands of period k before the ``HOST_Sync`` of k+1.

The reader waits with ``select`` on the buses' file descriptors where every bus has one
(socketcan, udp_multicast) and polls in 1 ms slices otherwise (python-can ``virtual``).
"""

from __future__ import annotations

import heapq
import select
import time
from collections.abc import Sequence

import can

#: the poll slice [s] for buses without a file descriptor
POLL_SLICE = 1e-3


class MergedReader:
    """Receive from several buses in kernel order (see module doc); ``send`` is not offered:
    a sender picks its bus."""

    def __init__(self, buses: Sequence[can.BusABC]) -> None:
        if not buses:
            raise ValueError("MergedReader: expected at least one bus, but got none")
        self.buses = list(buses)
        #: confirmed frames, a heap on (receive time, sequence); the frames of the last
        #: drain wait in ``_new`` until the next drain confirms them. A heap, not a list
        #: scanned per frame: a reader that falls behind a busy bus must not get slower
        #: with its backlog (it did, until a drive's SDO answer waited for seconds)
        self._heap: list[tuple[float, int, can.Message]] = []
        self._new: list[tuple[float, int, can.Message]] = []
        self._seq = 0
        try:
            self._fds: list[int] | None = [b.fileno() for b in self.buses]
        except (NotImplementedError, AttributeError, OSError):
            self._fds = None

    def _drain(self) -> None:
        """Confirm what is buffered, then take every frame now waiting on every bus."""
        for item in self._new:
            heapq.heappush(self._heap, item)
        self._new = []
        for bus in self.buses:
            while (msg := bus.recv(timeout=0.0)) is not None:
                self._seq += 1
                self._new.append((float(msg.timestamp), self._seq, msg))

    def _wait(self, timeout: float) -> None:
        if self._fds is not None:
            select.select(self._fds, [], [], max(0.0, timeout))
        else:
            time.sleep(min(POLL_SLICE, max(0.0, timeout)))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame of any bus in receive order, or None after ``timeout`` [s]."""
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            self._drain()
            if self._heap or self._new:
                first_new = min((f[:2] for f in self._new), default=None)
                if self._heap and (first_new is None or self._heap[0][:2] < first_new):
                    return heapq.heappop(self._heap)[2]
                continue  # the first frame is unconfirmed: one more drain confirms it
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                return None
            self._wait(1.0 if left is None else left)
