"""Recordings survive a SIGKILL of the recorder and read back in python-can (and asammdf)."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
import pytest

from eha_ctrl.errors import RecordingError
from recordings.recorder import Recorder, read_log, recover_mf4

CHILD = textwrap.dedent(
    """
    import mmap, struct, sys, time
    import can
    from recordings.recorder import Recorder
    rec = Recorder(sys.argv[1])
    with open(sys.argv[2], "r+b") as f:
        produced = mmap.mmap(f.fileno(), 8)
    print("ready", flush=True)
    k = 0
    due = time.monotonic()
    while True:
        data = struct.pack("<Id", k, time.time())
        rec.on_message_received(can.Message(arbitration_id=0x220, data=data, is_fd=True,
                                            timestamp=time.time()))
        produced[:8] = struct.pack("<q", k)
        k += 1
        due = max(due + 0.001, time.monotonic())  # 1 kHz at most, no catch-up bursts
        time.sleep(max(0.0, due - time.monotonic()))
    """
)
#: Frames the recorder may lose at a kill: those since its last flush (every 50 ms, at
#: most one frame per ms here), with the same again as margin for a late flush thread.
MAX_LOST_FRAMES = 100


def frames(msgs: list[can.Message]) -> list[tuple[int, float]]:
    return [struct.unpack("<Id", bytes(m.data[:12])) for m in msgs]


def _wait_for_snapshot(path: Path, child: subprocess.Popen[str], limit_s: float = 30.0) -> None:
    """Until the MF4 holds its first snapshot (readable), or the child died, or ``limit_s``."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end and child.poll() is None:
        try:
            if read_log(path):
                return
        except RecordingError:
            pass
        time.sleep(0.1)


@pytest.mark.parametrize("ext", [".blf", ".asc", ".log", ".csv", ".mf4"])
def test_sigkill_leaves_a_readable_file_with_all_but_the_last_100_ms(tmp_path: Path,
                                                                     ext: str) -> None:
    path = tmp_path / f"rec{ext}"
    counter = tmp_path / "produced"
    counter.write_bytes(struct.pack("<q", -1))
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(counter)],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "ready"
    time.sleep(0.6)
    if ext == ".mf4":
        _wait_for_snapshot(path, child)
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    produced = struct.unpack("<q", counter.read_bytes())[0]
    if ext == ".mf4":
        # the MF4 itself holds the last snapshot (<= 1 s old); the journal holds the rest
        snap = frames(read_log(path))
        assert [k for k, _ in snap] == list(range(len(snap)))
        assert recover_mf4(path) >= len(snap)
    got = frames(read_log(path))
    assert got, "no frame recorded"
    ks = [k for k, _ in got]
    assert ks == list(range(len(ks)))  # nothing lost in between, no torn record
    assert ks[-1] >= produced - MAX_LOST_FRAMES  # at most the last ~100 ms lost


def test_clean_stop_round_trip(tmp_path: Path) -> None:
    for ext in (".blf", ".asc", ".log", ".mf4"):
        path = tmp_path / f"clean{ext}"
        with Recorder(path) as rec:
            for k in range(500):
                rec.on_message_received(can.Message(arbitration_id=0x100 + k % 3, is_fd=True,
                                                    data=struct.pack("<Id", k, 0.0),
                                                    timestamp=1000.0 + k * 1e-3))
        got = read_log(path)
        assert [struct.unpack("<I", bytes(m.data[:4]))[0] for m in got] == list(range(500))
        assert not Recorder.journal_path(path).exists()


def test_bad_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"expected one of .*but got '.txt'"):
        Recorder(tmp_path / "x.txt")
    bad = tmp_path / "bad.log"
    bad.write_text("(1.0) vcan0 100#0011\nthis is not a frame\n")
    with pytest.raises(RecordingError, match=r"bad.log: malformed recording at frame 2"):
        read_log(bad)
