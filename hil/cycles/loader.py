"""Load cycles from CSV files with units in the header.

Format (UTF-8, comma separated, ``.`` as decimal point)::

    # lines starting with '#' before the header are comments
    t [s], x [mm], F [kN]
    0.00, 120.0, -4.2
    0.01, 120.3, -4.3

* Exactly three columns: the time ``t``, the rod position ``x`` and the load, either ``F``
  (force on the rod, + = pulling it out) or ``p_load`` (p_pist - alpha*p_rod, + = piston
  side loaded).
* Units: t in s or ms; x in m, cm or mm; F in N or kN; p_load in Pa, kPa, bar or MPa.
* Time strictly increasing; every field a finite number.

Every error is a :class:`~eha_ctrl.errors.RecordingError` that names the file, the 1-based
line and, for a field, the 1-based column.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import numpy as np

from eha_ctrl.errors import RecordingError
from hil.cycles.model import LoadCycle

__all__ = ["BUILTIN", "UNITS", "builtin_path", "load_builtin", "load_cycle", "parse_cycle"]

# unit -> factor to SI, per column name
UNITS: dict[str, dict[str, float]] = {
    "t": {"s": 1.0, "ms": 1e-3},
    "x": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "F": {"N": 1.0, "kN": 1e3},
    "p_load": {"Pa": 1.0, "kPa": 1e3, "bar": 1e5, "MPa": 1e6},
}

_HEAD = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*\[([^\[\]]+)\]\s*$")

BUILTIN: dict[str, str] = {
    "1.8t_dig_dump_arm": "excavator_1p8t_dig_dump_arm.csv",
    **{f"18t_{c}_{a}": f"excavator_18t_{c}_{a}.csv"
       for c in ("dig_dump", "air_grading", "excavating") for a in ("boom", "arm", "bucket")},
}


def _header(line: str, where: str) -> tuple[list[str], list[float]]:
    fields = line.split(",")
    if len(fields) != 3:
        raise RecordingError(f"{where}: expected 3 header columns 't [..], x [..], F|p_load "
                             f"[..]', but got {len(fields)}")
    names, factors = [], []
    for i, field in enumerate(fields):
        m = _HEAD.match(field)
        if not m:
            raise RecordingError(f"{where}: column {i + 1}: expected 'name [unit]', but got "
                                 f"{field.strip()!r}")
        name, unit = m.group(1), m.group(2).strip()
        allowed = ("t",) if i == 0 else ("x",) if i == 1 else ("F", "p_load")
        if name not in allowed:
            raise RecordingError(f"{where}: column {i + 1}: expected {' or '.join(allowed)}, "
                                 f"but got {name!r}")
        if unit not in UNITS[name]:
            raise RecordingError(f"{where}: column {i + 1} ({name}): expected a unit in "
                                 f"{sorted(UNITS[name])}, but got [{unit}]")
        names.append(name)
        factors.append(UNITS[name][unit])
    return names, factors


def parse_cycle(lines: Iterable[str], source: str, name: str) -> LoadCycle:
    """Parse the lines of a load-cycle CSV (format in the module docstring)."""
    names: list[str] | None = None
    factors: list[float] = []
    rows: list[tuple[float, float, float]] = []
    first_data = 0
    lineno = 0
    for lineno, raw in enumerate(lines, start=1):
        line = raw.rstrip("\r\n")
        where = f"{source}: line {lineno}"
        if names is None:
            if line.startswith("#") or not line.strip():
                continue
            names, factors = _header(line, where)
            first_data = lineno + 1
            continue
        fields = line.split(",")
        if len(fields) != 3:
            raise RecordingError(f"{where}: expected 3 fields, but got {len(fields)}")
        vals = []
        for col, f in enumerate(fields):
            try:
                v = float(f)
            except ValueError:
                raise RecordingError(f"{where}: column {col + 1} ({names[col]}): expected a "
                                     f"number, but got {f.strip()!r}") from None
            if not math.isfinite(v):
                raise RecordingError(f"{where}: column {col + 1} ({names[col]}): expected a "
                                     f"finite number, but got {f.strip()!r}")
            vals.append(v * factors[col])
        if rows and vals[0] <= rows[-1][0]:
            raise RecordingError(f"{where}: column 1 (t): expected a time after "
                                 f"{rows[-1][0]!r} s, but got {vals[0]!r} s")
        rows.append((vals[0], vals[1], vals[2]))
    if names is None:
        raise RecordingError(f"{source}: line {lineno + 1}: expected a header, but got end of file")
    if len(rows) < 2:
        raise RecordingError(f"{source}: line {max(lineno, first_data)}: expected at least 2 "
                             f"data lines, but got {len(rows)}")
    a = np.array(rows)
    kind = "force" if names[2] == "F" else "p_load"
    return LoadCycle(name, a[:, 0], a[:, 1], a[:, 2], kind, source)


def load_cycle(path: str | os.PathLike[str], name: str | None = None) -> LoadCycle:
    """Load a user's load cycle from a CSV file (format in the module docstring)."""
    p = Path(path)
    try:
        with p.open("r", encoding="utf-8", newline="") as fh:
            return parse_cycle(fh, str(p), name if name is not None else p.stem)
    except OSError as exc:
        raise RecordingError(f"{p}: expected a readable CSV file, but got: "
                             f"{exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{p}: expected UTF-8 text, but got byte {exc.start}") from None


def builtin_path(name: str) -> Path:
    """Path of a shipped cycle (see ``BUILTIN``)."""
    if name not in BUILTIN:
        raise RecordingError(f"load cycle: expected one of {sorted(BUILTIN)}, but got {name!r}")
    return Path(str(resources.files("hil.cycles") / "data" / BUILTIN[name]))


def load_builtin(name: str) -> LoadCycle:
    """A shipped load cycle by name (see ``BUILTIN`` and ``hil/cycles/data/README.md``)."""
    return load_cycle(builtin_path(name), name)
