"""Pick a loader from the file name."""

from __future__ import annotations

import os
from pathlib import Path

from eha_ctrl.errors import RecordingError
from recordings.core import Recording
from recordings.csvfile import from_csv
from recordings.matfile import from_emps_mat
from recordings.mf4 import from_mf4

LOADERS = {".mat": from_emps_mat, ".csv": from_csv, ".mf4": from_mf4}


def load(path: str | os.PathLike[str]) -> Recording:
    """Load a recording by suffix: .mat (EMPS), .csv (units in header), .mf4."""
    p = Path(path)
    try:
        loader = LOADERS[p.suffix.lower()]
    except KeyError:
        raise RecordingError(
            f"{p}: expected a suffix in {sorted(LOADERS)}, but got {p.suffix!r}"
        ) from None
    return loader(p)
