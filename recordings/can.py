"""CAN logs: the one reading loop and the one decode loop of every CAN-log reader.

* :func:`iter_log` — the frames of any log python-can reads (.asc, .blf, .csv, .log, .mf4,
  .trc, ...), a malformed file a :class:`RecordingError` naming the file and the frame;
* :func:`decoded_frames` — frames decoded through a DBC-based decoder, error and remote
  frames and frames the decoder does not know skipped, an undecodable one a
  :class:`RecordingError` naming the file, the frame and its ID;
* :func:`from_can_log` — a log decoded through a cantools database into one channel per
  signal. The rig's per-period channels (:mod:`recordings.drives`) use the same loops.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from can_db.canimport import mf4_ready
from eha_ctrl.errors import RecordingError
from recordings.core import Recording

if TYPE_CHECKING:
    import can


class UndecodableFrame(Exception):
    """A decoder's verdict on a frame of a message it knows that it cannot decode."""


#: a frame -> (message name, signal values), or None if the frame is not one it knows
Decoder = Callable[["can.Message"], "tuple[str, Mapping[str, float]] | None"]


def iter_log(path: str | os.PathLike[str]) -> Iterator[can.Message]:
    """The frames of a log python-can reads, in file order.

    A file that does not open or a malformed frame raises :class:`RecordingError` naming
    the file (and the frame, counted from 1).
    """
    import can

    p = Path(path)
    if p.suffix.lower() == ".mf4":
        mf4_ready()
    try:
        reader = can.LogReader(p)
    except Exception as exc:  # the readers' header parsers raise struct.error, BLFParseError...
        raise RecordingError(f"{p}: cannot open recording: {type(exc).__name__}: {exc}") from None
    n = 0
    try:
        for msg in reader:
            n += 1
            yield msg
    except Exception as exc:  # python-can's readers raise a variety of parse errors
        raise RecordingError(
            f"{p}: malformed recording at frame {n + 1}: {type(exc).__name__}: {exc}"
        ) from None
    finally:
        reader.stop()


def decoded_frames(frames: Iterable[can.Message], decode: Decoder, source: str
                   ) -> Iterator[tuple[can.Message, str, Mapping[str, float]]]:
    """(frame, message name, signal values) of every frame ``decode`` knows, in order.

    Error and remote frames are skipped, and so are frames ``decode`` returns None for; a
    frame it raises :class:`UndecodableFrame` for raises :class:`RecordingError`
    ``SOURCE: frame N (ID 0x...): ...`` (N counted from 1 over all frames).
    """
    for n, msg in enumerate(frames, start=1):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        try:
            got = decode(msg)
        except UndecodableFrame as exc:
            raise RecordingError(f"{source}: frame {n} (ID 0x{msg.arbitration_id:03X}): "
                                 f"{exc}") from None
        if got is not None:
            yield msg, got[0], got[1]


def dbc_decoder(db: Any) -> Decoder:
    """A decoder of the frames whose ID is in ``db`` (a ``cantools.database.Database``)."""

    def decode(msg: can.Message) -> tuple[str, Mapping[str, float]] | None:
        try:
            spec = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            return None
        try:
            values = db.decode_message(msg.arbitration_id, bytes(msg.data),
                                       decode_choices=False)
        except Exception as exc:
            raise UndecodableFrame(f"expected a frame of {spec.name} decodable by the DBC, "
                                   f"but got: {exc}") from None
        return spec.name, values

    return decode


def from_can_log(path: str | os.PathLike[str], db: Any) -> Recording:
    """Decode a CAN log into one channel per DBC signal, named ``MESSAGE.SIGNAL``.

    The log is read with ``can.LogReader`` (:func:`iter_log`); every frame whose ID is in
    ``db`` (a ``cantools.database.Database``) is decoded with ``db.decode_message``; other
    frames are skipped. Each message's signals are sampled at that message's receive
    times; the channels are then put on the time base of all decoded frames by holding
    the last received value (a channel is NaN-free only once its message has been seen:
    samples before its first frame raise RecordingError). Units come from the DBC (``-``
    if it has none). Time is relative to the first frame.
    """
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: expected a readable CAN log, but it does not exist")
    times: list[float] = []
    per_signal: dict[str, list[tuple[int, float]]] = defaultdict(list)
    units: dict[str, str] = {}
    for msg, _, values in decoded_frames(iter_log(p), dbc_decoder(db), str(p)):
        spec = db.get_message_by_frame_id(msg.arbitration_id)
        k = len(times)
        times.append(float(msg.timestamp))
        for sig in spec.signals:
            if sig.name in values:
                channel = f"{spec.name}.{sig.name}"
                per_signal[channel].append((k, float(values[sig.name])))
                units[channel] = sig.unit or "-"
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
