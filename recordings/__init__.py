"""Recordings: named channels with units on one time base, from files of several formats.

Every loader returns a :class:`Recording`; a file that cannot be read raises
:class:`~eha_ctrl.errors.RecordingError` naming the file and the line (CSV), the
field (MAT, MF4) or the frame (CAN log). Loaders never write anything.

* :mod:`recordings.core` — the :class:`Recording`; :mod:`recordings.load` — by suffix
  (and contents): .mat, .csv, .mf4, and the CAN logs .blf, .asc, .log, python-can .csv and
  bus-logging .mf4 (decoded by :mod:`recordings.drives`);
* :mod:`recordings.csvfile`, :mod:`recordings.matfile`, :mod:`recordings.mf4` — the formats;
* :mod:`recordings.can` — CAN logs: the one reading and decode loop, any DBC's signals;
* :mod:`recordings.drives` — a rig's CAN log as per-period channels (the drives' frames too);
* :mod:`recordings.recorder` — crash-safe recording of a bus, and reading logs back.

>>> import numpy as np
>>> rec = Recording.from_arrays({"t": np.arange(3) * 1e-3, "x": np.zeros(3)},
...                             {"t": "s", "x": "m"}, source="<doc>")
>>> rec.n, rec.dt, rec.unit("x")
(3, 0.001, 'm')
"""

import can_db.canimport  # noqa: F401  (first: python-can without its MF4 start-up import)
from recordings.can import from_can_log
from recordings.core import Recording
from recordings.csvfile import from_csv, to_csv_text
from recordings.load import load
from recordings.matfile import from_emps_mat
from recordings.mf4 import from_mf4

__all__ = [
    "Recording",
    "from_can_log",
    "from_csv",
    "from_emps_mat",
    "from_mf4",
    "load",
    "to_csv_text",
]
