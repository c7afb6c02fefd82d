"""CAN logs (any python-can log format), decoded through a cantools database."""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from eha_ctrl.errors import RecordingError
from recordings.core import Recording


def from_can_log(path: str | os.PathLike[str], db: Any) -> Recording:
    """Decode a CAN log into one channel per DBC signal, named ``MESSAGE.SIGNAL``.

    The log is read with ``can.LogReader`` (.asc, .blf, .csv, .log, .trc, ...); every
    frame whose ID is in ``db`` (a ``cantools.database.Database``) is decoded with
    ``db.decode_message``; other frames are skipped. Each message's signals are sampled
    at that message's receive times; the channels are then put on the time base of all
    decoded frames by holding the last received value (a channel is NaN-free only once
    its message has been seen: samples before its first frame raise RecordingError).
    Units come from the DBC (``-`` if it has none). Time is relative to the first frame.
    """
    import can

    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: expected a readable CAN log, but it does not exist")
    times: list[float] = []
    per_signal: dict[str, list[tuple[int, float]]] = defaultdict(list)
    units: dict[str, str] = {}
    try:
        reader = can.LogReader(str(p))
    except Exception as exc:
        raise RecordingError(f"{p}: expected a python-can log file, but got: {exc}") from None
    try:
        for frame_no, msg in enumerate(reader):
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            try:
                spec = db.get_message_by_frame_id(msg.arbitration_id)
            except KeyError:
                continue
            try:
                values = db.decode_message(msg.arbitration_id, bytes(msg.data),
                                           decode_choices=False)
            except Exception as exc:
                raise RecordingError(
                    f"{p}: frame {frame_no} (ID 0x{msg.arbitration_id:X}): expected a frame "
                    f"of {spec.name} decodable by the DBC, but got: {exc}"
                ) from None
            k = len(times)
            times.append(float(msg.timestamp))
            for sig in spec.signals:
                if sig.name in values:
                    name = f"{spec.name}.{sig.name}"
                    per_signal[name].append((k, float(values[sig.name])))
                    units[name] = sig.unit or "-"
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"{p}: expected a readable CAN log, but got: {exc}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop):
            stop()
    if len(times) < 2:
        raise RecordingError(f"{p}: expected at least 2 frames known to the DBC, "
                             f"but got {len(times)}")
    t = np.asarray(times) - times[0]
    # frames with identical receive times are nudged to keep the time base increasing
    t = np.maximum.accumulate(t + np.arange(t.size) * 1e-9)
    channels: dict[str, np.ndarray] = {"t": t}
    first = max(samples[0][0] for samples in per_signal.values())
    for name, samples in per_signal.items():
        idx = np.array([s[0] for s in samples])
        val = np.array([s[1] for s in samples])
        pos = np.searchsorted(idx, np.arange(t.size), side="right") - 1
        channels[name] = np.where(pos >= 0, val[np.maximum(pos, 0)], np.nan)
    channels = {k: v[first:] for k, v in channels.items()}
    channels["t"] = channels["t"] - channels["t"][0]
    units["t"] = "s"
    return Recording.from_arrays(channels, units, source=str(p), time="t")
