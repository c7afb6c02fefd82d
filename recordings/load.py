"""Pick a loader from the file name (and, for ``.csv`` and ``.mf4``, its contents).

| suffix | contents | loader |
|---|---|---|
| ``.mat`` | MATLAB 5 (EMPS benchmark layout) | :func:`recordings.matfile.from_emps_mat` |
| ``.csv`` | channels with units in the header | :func:`recordings.csvfile.from_csv` |
| ``.csv`` | a python-can frame log (header ``timestamp,arbitration_id,...``) | CAN log |
| ``.mf4`` | decoded channels with units | :func:`recordings.mf4.from_mf4` |
| ``.mf4`` | bus logging (``CAN_DataFrame`` groups, asammdf / python-can ``MF4Writer``) | CAN log |
| ``.blf``, ``.asc``, ``.log`` | python-can's BLF, ASC and candump logs | CAN log |

A CAN log is decoded through the project's DBC (and the real drives' protocols) into the
rig's per-period channels by :func:`recordings.drives.load_can_recording`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from eha_ctrl.errors import RecordingError
from recordings.core import Recording
from recordings.csvfile import from_csv
from recordings.matfile import from_emps_mat
from recordings.mf4 import from_mf4

#: the header line python-can's CSVWriter starts a frame log with (its first fields)
CAN_CSV_HEADER = "timestamp,arbitration_id"
#: the channel group name of CAN data frames in an ASAM MDF bus logging file
MF4_BUS_GROUP = "CAN_DataFrame"
#: suffixes that are always CAN logs (python-can's readers)
CAN_LOG_SUFFIXES = (".blf", ".asc", ".log")


def _can_log(path: Path) -> Recording:
    from recordings.drives import load_can_recording

    if not path.is_file():
        raise RecordingError(f"{path}: expected a readable CAN log, but it does not exist")
    return load_can_recording(path)


def is_can_csv(path: Path) -> bool:
    """True if ``path`` is a frame log of python-can's CSVWriter (by its header line)."""
    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            first = fh.readline()
    except OSError:
        return False
    return first.strip().replace(" ", "").startswith(CAN_CSV_HEADER)


def is_bus_logging_mf4(path: Path) -> bool:
    """True if ``path`` is an MDF4 bus logging file (it has ``CAN_DataFrame`` channels)."""
    if not path.is_file():
        return False
    from asammdf import MDF

    try:
        mdf = MDF(str(path))
    except Exception:  # not readable as MDF at all: the channel loader names the problem
        return False
    try:
        return any(n == MF4_BUS_GROUP or n.startswith(MF4_BUS_GROUP + ".")
                   for n in mdf.channels_db)
    finally:
        mdf.close()


def _csv(path: Path) -> Recording:
    return _can_log(path) if is_can_csv(path) else from_csv(path)


def _mf4(path: Path) -> Recording:
    return _can_log(path) if is_bus_logging_mf4(path) else from_mf4(path)


LOADERS: dict[str, Callable[[Path], Recording]] = {
    ".mat": from_emps_mat, ".csv": _csv, ".mf4": _mf4,
    **{s: _can_log for s in CAN_LOG_SUFFIXES},
}


def load(path: str | os.PathLike[str]) -> Recording:
    """Load a recording by suffix (see the module doc): .mat, .csv, .mf4, .blf, .asc, .log."""
    p = Path(path)
    try:
        loader = LOADERS[p.suffix.lower()]
    except KeyError:
        raise RecordingError(
            f"{p}: expected a suffix in {sorted(LOADERS)}, but got {p.suffix!r}"
        ) from None
    return loader(p)
