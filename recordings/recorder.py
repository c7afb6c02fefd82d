"""Crash-safe CAN recording in the formats other tools open (chosen by extension).

``.blf``, ``.asc``, ``.log`` (candump) and ``.csv`` are written with python-can's
writers into a sink that reaches the disk only in whole records, one ``write``
system call at a time, at least every ``flush_interval`` seconds: a recorder
killed at any instant (SIGKILL included) leaves a file that python-can reads up
to the last flush. BLF containers are kept small so that a flush holds complete
containers.

``.mf4`` (ASAM MDF 4 via asammdf) cannot be appended record by record; the
recorder keeps a candump journal next to it (``NAME.mf4.journal.log``, crash-safe
as above) and writes the MF4 atomically from the journal every
``mf4_snapshot_interval`` seconds and at :meth:`Recorder.stop`. After a crash the
MF4 holds the frames up to its last snapshot and :func:`recover_mf4` rebuilds it
from the journal.
"""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path
from typing import Any

import can

from can_db.canimport import mf4_ready
from eha_ctrl.errors import RecordingError
from recordings.can import iter_log

FORMATS = (".blf", ".asc", ".log", ".csv", ".mf4")


class _Sink(io.RawIOBase):
    """A binary file that writes pending bytes in one syscall on flush (or seek)."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pending: list[bytes] = []
        self._n = 0
        self._lock = threading.Lock()

    def writable(self) -> bool:
        return True

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        data = bytes(b)
        with self._lock:
            self._pending.append(data)
            self._n += len(data)
        return len(data)

    def flush(self) -> None:
        with self._lock:
            if self._pending and not self.closed:
                data = b"".join(self._pending)
                self._pending.clear()
                self._n = 0
                view = memoryview(data)
                while view:
                    k = os.write(self._fd, view)
                    view = view[k:]

    def tell(self) -> int:
        with self._lock:
            return os.lseek(self._fd, 0, os.SEEK_CUR) + self._n

    def seek(self, offset: int, whence: int = 0) -> int:
        self.flush()
        return os.lseek(self._fd, offset, whence)

    def read(self, size: int = -1) -> bytes:
        self.flush()
        if size is None or size < 0:
            chunks = []
            while chunk := os.read(self._fd, 1 << 16):
                chunks.append(chunk)
            return b"".join(chunks)
        return os.read(self._fd, size)

    def readinto(self, b: Any) -> int:
        data = self.read(len(b))
        b[: len(data)] = data
        return len(data)

    def fsync(self) -> None:
        self.flush()
        os.fsync(self._fd)

    def close(self) -> None:
        if not self.closed:
            self.flush()
            os.close(self._fd)
        super().close()


class _TextSink(io.TextIOBase):
    """Text front of a :class:`_Sink`: whole lines only reach the disk."""

    def __init__(self, raw: _Sink) -> None:
        super().__init__()
        self.raw = raw
        self._partial = ""

    def writable(self) -> bool:
        return True

    def write(self, s: str) -> int:
        text = self._partial + s
        cut = text.rfind("\n") + 1
        if cut:
            self.raw.write(text[:cut].encode("utf-8"))
        self._partial = text[cut:]
        return len(s)

    def flush(self) -> None:
        self.raw.flush()

    def close(self) -> None:
        if self._partial:
            self.raw.write(self._partial.encode("utf-8"))
            self._partial = ""
        self.raw.close()
        super().close()


def _writer_for(path: Path, sink: _Sink) -> can.Listener:
    ext = path.suffix.lower()
    if ext == ".blf":
        return can.BLFWriter(sink, max_container_size=2048)  # type: ignore[arg-type]
    text = _TextSink(sink)
    if ext == ".asc":
        return can.ASCWriter(text)  # type: ignore[arg-type]
    if ext == ".log":
        return can.CanutilsLogWriter(text)  # type: ignore[arg-type]
    if ext == ".csv":
        return can.CSVWriter(text)  # type: ignore[arg-type]
    raise RecordingError(f"{path}: expected one of {FORMATS}, but got {ext!r}")


class Recorder(can.Listener):
    """Records every frame given to :meth:`on_message_received` (a python-can Listener).

    Use with a ``can.Notifier`` or call it directly; a background thread flushes at
    least every ``flush_interval`` [s].
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval: float = 0.05,
        mf4_snapshot_interval: float = 1.0,
        fsync: bool = False,
    ) -> None:
        self.path = Path(path)
        ext = self.path.suffix.lower()
        if ext not in FORMATS:
            raise RecordingError(f"{self.path}: expected one of {FORMATS}, but got {ext!r}")
        if not 0.001 <= flush_interval <= 1.0:
            raise RecordingError(
                f"flush_interval [s]: expected 0.001..1.0, but got {flush_interval}"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._mf4 = ext == ".mf4"
        target = self.journal_path(self.path) if self._mf4 else self.path
        self._sink = _Sink(target)
        self._writer = _writer_for(target, self._sink)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._fsync = fsync
        self.count = 0
        self._mf4_interval = mf4_snapshot_interval
        if self._mf4:
            recover_mf4(self.path)  # a valid (empty) MF4 exists from the start
        self._threads = [threading.Thread(target=self._flusher, args=(flush_interval,),
                                          name="recorder-flush", daemon=True)]
        if self._mf4:
            # its own thread: a snapshot of a long journal takes far longer than a flush
            # period, and the journal must go on being flushed meanwhile
            self._threads.append(threading.Thread(target=self._snapshotter,
                                                  name="recorder-mf4", daemon=True))
        for thread in self._threads:
            thread.start()

    @staticmethod
    def journal_path(path: Path) -> Path:
        return path.with_name(path.name + ".journal.log")

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            self._writer.on_message_received(msg)
            self.count += 1

    def _flush_now(self) -> None:
        with self._lock:
            self._sink.flush()
            if self._fsync:
                os.fsync(self._sink._fd)

    def _flusher(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self._flush_now()

    def _snapshotter(self) -> None:
        while not self._stop.wait(self._mf4_interval):
            with self._lock:  # the journal's size between two flushes: whole lines only
                self._sink.flush()
                size = os.fstat(self._sink._fd).st_size
            _write_mf4(self.path, _journal_frames(self.journal_path(self.path), size))

    def stop(self) -> None:
        """Finish the file (headers, trailers) and close it."""
        if self._stop.is_set():
            return
        self._stop.set()
        for thread in self._threads:
            thread.join()
        with self._lock:
            self._writer.stop()
            self._sink.close()
        if self._mf4:
            recover_mf4(self.path)
            self.journal_path(self.path).unlink(missing_ok=True)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def recover_mf4(path: str | os.PathLike[str]) -> int:
    """Write ``path`` (.mf4) atomically from its candump journal; returns the frame count."""
    p = Path(path)
    journal = Recorder.journal_path(p)
    if not journal.exists():
        raise RecordingError(f"{p}: no journal {journal.name} to recover from")
    msgs = list(read_log(journal))
    _write_mf4(p, msgs)
    return len(msgs)


def _journal_frames(journal: Path, size: int) -> list[can.Message]:
    """The frames of the first ``size`` bytes of a candump journal."""
    with open(journal, "rb") as f:
        text = f.read(size).decode("utf-8")
    try:
        return list(can.CanutilsLogReader(io.StringIO(text)))
    except Exception as exc:  # python-can's reader raises a variety of parse errors
        raise RecordingError(f"{journal}: malformed journal: {type(exc).__name__}: {exc}"
                             ) from None


def _write_mf4(path: Path, msgs: list[can.Message]) -> None:
    """``path`` written atomically (a temporary file, then a rename) with ``msgs``."""
    tmp = path.with_name(path.name + ".tmp")
    mf4_ready()
    with can.MF4Writer(tmp) as w:
        for m in msgs:
            w.on_message_received(m)
    os.replace(tmp, path)


def read_log(path: str | os.PathLike[str]) -> list[can.Message]:
    """All frames of a recording python-can reads (BLF, ASC, candump, CSV, MF4).

    A malformed file raises :class:`RecordingError` naming the file and the frame.
    """
    return list(iter_log(path))
