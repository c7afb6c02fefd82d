"""The daemon's black box: every frame it sends and receives, written off the real-time path.

    eha-ctrl run --channel can0 --record run.blf

The format follows the suffix: ``.blf``, ``.asc``, ``.log`` (candump) and ``.csv`` are
python-can's writers, ``.mf4`` its ASAM MDF bus logging writer (``can.MF4Writer``, through
asammdf); all are chosen by :func:`can.Logger`. The MF4 writer takes ~150 us a frame (one
asammdf ``extend`` each), more than a 1 kHz loop's ten frames a period leave: an ``.mf4``
run is written to a BLF journal beside it (``.NAME.tmp.mf4.journal.blf``) and converted
with python-can's reader and MF4 writer at close, after the loop has ended.

Each of the daemon's buses is wrapped in a :class:`RecordingBus`: a frame received
(``recv``) or sent (``send``, a copy stamped with the wall clock and marked as sent) is
appended to a bounded queue and nothing more; the loop never waits on a lock, the disk or
the writer. A writer thread empties the queue into the file; started before the daemon takes
SCHED_FIFO (which is per thread), it runs at normal priority. A full queue drops the frame
and counts it; the writer thread logs a rising count (at most once a second), and
:meth:`BlackBox.close` logs the totals and returns them for the daemon's statistics.

The file is written under a temporary name beside the target (``.NAME.tmp.SUFFIX``) and
renamed to the target only once the writer has finished it, at the daemon's exit (an error
exit included): the target name never holds a half-written file. After a crash the
temporary file stays behind (for BLF, ASC, candump and CSV readable up to the last block
written); the next recording to the same name replaces it.
"""

from __future__ import annotations

import collections
import importlib.util
import logging
import os
import threading
import time
from pathlib import Path
from typing import Any

import can

from can_db.canimport import mf4_ready
from eha_ctrl.errors import ParamError

log = logging.getLogger("eha_ctrl.blackbox")

#: the formats by suffix (python-can's writers; .mf4 needs asammdf)
FORMATS = (".blf", ".asc", ".log", ".csv", ".mf4")
#: frames the queue holds before it drops (about 6 s of a 1 kHz loop with ten frames each)
QUEUE_FRAMES = 65536
#: how long the writer thread sleeps when the queue is empty [s]
WRITER_POLL = 0.02
#: frames the writer writes before it sleeps WRITER_YIELD [s], releasing the interpreter lock
WRITER_BATCH = 8
WRITER_YIELD = 1e-4


def temporary_path(path: Path) -> Path:
    """The name a recording is written under until it is complete."""
    return path.with_name(f".{path.stem}.tmp{path.suffix}")


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:  # e.g. its directory is a file: there is nothing to remove
        pass


class BlackBox:
    """A bounded frame queue and the thread that writes it to ``path`` (see module doc)."""

    def __init__(self, path: str | os.PathLike[str], *, maxsize: int | None = None) -> None:
        """Opens the temporary file at once: a bad suffix, a missing package (.mf4:
        asammdf) or a directory that cannot be written raise ParamError before the bus
        is touched."""
        self.path = Path(path)
        ext = self.path.suffix.lower()
        if ext not in FORMATS:
            raise ParamError(f"--record {self.path}: expected a suffix in {list(FORMATS)}, "
                             f"but got {self.path.suffix!r}")
        self.tmp = temporary_path(self.path)
        # .mf4: python-can's MF4Writer costs ~150 us a frame, too slow for the loop's frame
        # rate; the run goes to a BLF journal, converted to the MF4 at close
        self.journal = (self.tmp.with_name(self.tmp.name + ".journal.blf") if ext == ".mf4"
                        else self.tmp)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if ext == ".mf4" and importlib.util.find_spec("asammdf") is None:
                # needed at close only: imported then (its import costs the loop GC time)
                raise ImportError("the .mf4 writer needs asammdf (pip install asammdf)")
            self._writer: Any = can.Logger(str(self.journal))
        except (OSError, ImportError, ValueError) as exc:
            _remove(self.journal)
            raise ParamError(f"--record {self.path}: cannot write a recording there: "
                             f"{type(exc).__name__}: {exc}") from None
        self.maxsize = QUEUE_FRAMES if maxsize is None else maxsize
        self._queue: collections.deque[can.Message] = collections.deque()
        self.frames = 0  #: frames written
        self.dropped = 0  #: frames dropped on a full queue
        self.error: str | None = None
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._write, name="blackbox-writer",
                                        daemon=True)
        self._thread.start()

    def add(self, msg: can.Message) -> None:
        """Queue one frame (the real-time side: never blocks; a full queue drops it)."""
        if len(self._queue) >= self.maxsize or self.error is not None:
            self.dropped += 1
        else:
            self._queue.append(msg)

    def sent(self, msg: can.Message, channel: Any = None) -> None:
        """Queue a copy of a frame this node sent, stamped now and marked as sent."""
        self.add(can.Message(
            timestamp=time.time(), arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=bytes(msg.data),
            is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
            error_state_indicator=msg.error_state_indicator, is_rx=False,
            channel=msg.channel if msg.channel is not None else channel, check=False))

    def wrap(self, bus: can.BusABC | None) -> RecordingBus | None:
        """``bus`` with every frame it receives and sends recorded (None stays None)."""
        return None if bus is None else RecordingBus(bus, self)

    def _drain(self) -> None:
        n = 0
        while self._queue:
            self._writer.on_message_received(self._queue.popleft())
            self.frames += 1
            n += 1
            if n % WRITER_BATCH == 0:
                # the interpreter lock goes to the loop: woken by a frame or its tick, it must
                # not wait for the writer's switch interval (5 ms)
                time.sleep(WRITER_YIELD)

    def _write(self) -> None:
        reported = 0
        last_report = 0.0
        try:
            while not self._stop.wait(WRITER_POLL):
                self._drain()
                if self.dropped > reported and time.monotonic() - last_report >= 1.0:
                    reported, last_report = self.dropped, time.monotonic()
                    log.warning("record %s: %d frames dropped so far (queue of %d full)",
                                self.path, reported, self.maxsize)
            self._drain()
        except Exception as exc:  # a full disk, a writer's error: the loop goes on
            self.error = f"{type(exc).__name__}: {exc}"
            log.error("record %s: writing failed, recording stopped: %s", self.path,
                      self.error)

    def close(self) -> dict[str, Any]:
        """Write what is queued, finish the file and rename it to the target; the totals
        (``file``, ``frames``, ``dropped``, ``error``) for the statistics. Idempotent."""
        if self._halt():
            try:
                self._writer.stop()
                if self.error is None and self.journal != self.tmp:
                    self._convert()
                if self.error is None:
                    os.replace(self.tmp, self.path)
            except Exception as exc:
                self.error = self.error or f"{type(exc).__name__}: {exc}"
            _remove(self.journal)
            if self.error is not None:
                _remove(self.tmp)
                log.error("record %s: not written: %s (%d frames dropped)", self.path,
                          self.error, self.dropped)
            else:
                log.info("record %s: %d frames written, %d dropped", self.path, self.frames,
                         self.dropped)
        return {"file": str(self.path), "frames": self.frames, "dropped": self.dropped,
                "error": self.error}

    def _convert(self) -> None:
        """The BLF journal into the temporary MF4 (python-can's reader and MF4Writer)."""
        t0 = time.monotonic()
        mf4_ready()
        reader = can.LogReader(str(self.journal))
        try:
            with can.Logger(str(self.tmp)) as writer:
                for msg in reader:
                    writer.on_message_received(msg)
        finally:
            reader.stop()
        log.info("record %s: MF4 written from its journal in %.1f s", self.path,
                 time.monotonic() - t0)

    def abort(self) -> None:
        """Stop without keeping a file (nothing was recorded worth keeping)."""
        if self._halt():
            try:
                self._writer.stop()
            finally:
                _remove(self.journal)

    def _halt(self) -> bool:
        """Stop the writer thread once; True the first time (the caller then finishes)."""
        if self._closed:
            return False
        self._closed = True
        self._stop.set()
        self._thread.join()
        return True


class RecordingBus(can.BusABC):
    """A bus whose every received and sent frame goes to a :class:`BlackBox` (see module
    doc); everything else is the wrapped bus's."""

    def __init__(self, bus: can.BusABC, box: BlackBox) -> None:
        self.bus = bus
        self.box = box
        self.channel_info = f"{bus.channel_info} (recorded)"
        # the channel received frames name (socketcan: the interface; virtual: its id)
        ch = getattr(bus, "channel", None)
        ch = ch if isinstance(ch, str | int) else getattr(bus, "channel_id", None)
        self._channel = ch if isinstance(ch, str | int) else None
        super().__init__(channel=self._channel if self._channel is not None else "")

    @property
    def protocol(self) -> can.CanProtocol:
        return self.bus.protocol

    def recv(self, timeout: float | None = None) -> can.Message | None:
        msg = self.bus.recv(timeout)
        if msg is not None:
            self.box.add(msg)
        return msg

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.bus.send(msg, timeout)
        self.box.sent(msg, self._channel)

    def fileno(self) -> int:
        return self.bus.fileno()

    def shutdown(self) -> None:
        try:
            self.bus.shutdown()
        finally:
            super().shutdown()
