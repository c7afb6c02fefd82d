"""CSV recordings with units in the header.

Format (UTF-8, comma separated, ``.`` as decimal point)::

    # constant kp = 160.18 [1/s]        optional leading lines, see below
    # any other line starting with '#' before the header is a comment
    t [s],x [m],p_pist [Pa]
    0.000,0.0500,3.1e5
    0.001,0.0501,3.1e5

* The header names every column as ``name [unit]``; names are unique, units are
  non-empty (use ``[-]`` for dimensionless). The first column is the time base, in [s].
* Every data line has exactly as many fields as the header, each a finite float.
* A leading ``# constant NAME = VALUE [UNIT]`` line stores a scalar (e.g. a gain).
* Blank lines are not allowed between data lines; a trailing newline is optional.

Errors name the file and the 1-based line number.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from eha_ctrl.errors import RecordingError
from recordings.core import Recording

_HEAD = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_.]*)\s*\[([^\[\]]+)\]\s*$")
_CONST = re.compile(
    r"^#\s*constant\s+([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(\S+)\s*\[([^\[\]]+)\]\s*$"
)


def _header(line: str, where: str) -> tuple[list[str], list[str]]:
    names, units = [], []
    for i, field in enumerate(line.split(",")):
        m = _HEAD.match(field)
        if not m:
            raise RecordingError(
                f"{where}: column {i + 1}: expected 'name [unit]', but got {field.strip()!r}"
            )
        if m.group(1) in names:
            raise RecordingError(f"{where}: expected unique column names, but got "
                                 f"{m.group(1)!r} twice")
        names.append(m.group(1))
        units.append(m.group(2).strip())
    if units[0] != "s":
        raise RecordingError(f"{where}: expected the first column in [s], but got [{units[0]}]")
    return names, units


def parse_csv(lines: Iterable[str], source: str) -> Recording:
    """Parse CSV text lines (see the module docstring) into a Recording."""
    consts: dict[str, float] = {}
    cunits: dict[str, str] = {}
    names: list[str] | None = None
    units: list[str] = []
    rows: list[list[float]] = []
    lineno = 0
    for lineno, raw in enumerate(lines, start=1):
        line = raw.rstrip("\r\n")
        where = f"{source}: line {lineno}"
        if names is None:
            if line.startswith("#"):
                m = _CONST.match(line)
                if m:
                    try:
                        consts[m.group(1)] = float(m.group(2))
                    except ValueError:
                        raise RecordingError(
                            f"{where}: expected a number for constant {m.group(1)!r}, "
                            f"but got {m.group(2)!r}"
                        ) from None
                    cunits[m.group(1)] = m.group(3).strip()
                continue
            names, units = _header(line, where)
            continue
        fields = line.split(",")
        if len(fields) != len(names):
            raise RecordingError(
                f"{where}: expected {len(names)} fields, but got {len(fields)}"
            )
        try:
            row = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise RecordingError(f"{where}: expected a number, but got {bad.strip()!r}") from None
        if not all(math.isfinite(v) for v in row):
            raise RecordingError(f"{where}: expected finite numbers, but got {line!r}")
        rows.append(row)
    if names is None:
        raise RecordingError(f"{source}: line {lineno + 1}: expected a header, but got end of file")
    if len(rows) < 2:
        raise RecordingError(
            f"{source}: line {lineno + 1}: expected at least 2 data lines, but got {len(rows)}"
        )
    table = np.array(rows, dtype=float)
    t = table[:, 0]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        data_line = lineno - len(rows) + 1 + i
        raise RecordingError(
            f"{source}: line {data_line}: expected time after {t[i - 1]!r}, but got {t[i]!r}"
        )
    return Recording.from_arrays(
        {n: table[:, i] for i, n in enumerate(names)}, dict(zip(names, units, strict=True)),
        source=source, time=names[0], constants=consts, constant_units=cunits,
    )


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def from_csv(path: str | os.PathLike[str]) -> Recording:
    """Load a CSV recording (format in the module docstring)."""
    p = Path(path)
    try:
        with p.open("r", encoding="utf-8", newline="") as fh:
            return parse_csv(fh, str(p))
    except OSError as exc:
        raise RecordingError(
            f"{p}: expected a readable CSV file, but got: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{p}: expected UTF-8 text, but got byte {exc.start}") from None


def to_csv_text(rec: Recording) -> str:
    """The CSV text of a recording (the time base first; inverse of :func:`parse_csv`)."""
    names = [rec.time, *rec.names]
    out = [f"# constant {k} = {v!r} [{rec.constant_units[k]}]" for k, v in rec.constants.items()]
    out.append(",".join(f"{n} [{rec.units[n]}]" for n in names))
    cols = np.column_stack([rec.channels[n] for n in names])
    out.extend(",".join(repr(float(v)) for v in row) for row in cols)
    return "\n".join(out) + "\n"
