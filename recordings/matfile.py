"""EMPS ``.mat`` files (MATLAB 5, as published with the EMPS benchmark)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import scipy.io

from eha_ctrl.errors import RecordingError
from recordings.core import Recording

#: channel -> unit of the EMPS benchmark vectors (vir is the controller output voltage)
EMPS_CHANNELS: dict[str, str] = {
    "t": "s",
    "qm": "m",
    "qg": "m",
    "vir": "V",
}
#: scalar gains stored in the file
EMPS_CONSTANTS: dict[str, str] = {"kp": "1/s", "kv": "V/(m/s)", "gtau": "N/V"}
EMPS_REQUIRED = ("t", "qm", "qg", "vir")


#: the unit of a variable whose unit the file does not give (MAT files store none)
UNKNOWN_UNIT = "?"


def _extra(name: str, a: np.ndarray, n: int, channels: dict[str, np.ndarray],
           units: dict[str, str], consts: dict[str, float], cunits: dict[str, str]) -> None:
    """Keep a variable the EMPS layout does not name: a vector of ``n`` samples as a
    channel, each column (or row) of an n-by-k matrix as ``NAME.j`` (from 1), a scalar as a
    constant, a struct's fields as ``NAME.FIELD``; anything else (text, cells, arrays of
    another length) has no place on the time base and is left out."""
    if a.dtype.names:  # a MATLAB struct: its fields, if it is a single one
        if a.size == 1:
            for f in a.dtype.names:
                _extra(f"{name}.{f}", np.asarray(a.ravel()[0][f]), n, channels, units,
                       consts, cunits)
        return
    if a.dtype.kind not in "fiub":
        return
    if a.size == 1:
        consts[name] = float(a.ravel()[0])
        cunits[name] = UNKNOWN_UNIT
    elif a.ndim <= 2 and a.size == n:
        channels[name] = a.ravel().astype(float)
        units[name] = UNKNOWN_UNIT
    elif a.ndim == 2 and n in a.shape:
        cols = a if a.shape[0] == n else a.T
        for j in range(cols.shape[1]):
            channels[f"{name}.{j + 1}"] = cols[:, j].astype(float)
            units[f"{name}.{j + 1}"] = UNKNOWN_UNIT


def from_emps_mat(path: str | os.PathLike[str]) -> Recording:
    """Load an EMPS benchmark file: qm, qg [m], vir [V], t [s].

    ``vir`` is the control voltage nu computed by the controller (it is called a force
    in the benchmark description; the force is gtau*vir). The gains kp, kv, gtau become
    ``constants``. Every other numeric variable is kept too (:func:`_extra`), with the
    unit ``?``: the benchmark's ``pulses_N`` among them, whose name suggests a force in N
    (what it does comes out of the data, see :mod:`diagnosis.inputs`).
    """
    p = Path(path)
    try:
        data = scipy.io.loadmat(str(p), squeeze_me=False)
    except FileNotFoundError:
        raise RecordingError(f"{p}: expected a readable .mat file, but it does not exist") from None
    except Exception as exc:  # scipy raises several types for a damaged file
        raise RecordingError(f"{p}: expected a MATLAB 5 .mat file, but got: {exc}") from None
    for key in EMPS_REQUIRED:
        if key not in data:
            have = sorted(k for k in data if not k.startswith("__"))
            raise RecordingError(f"{p}: expected field '{key}', but got fields {have}")
    channels: dict[str, np.ndarray] = {}
    for key in EMPS_CHANNELS:
        if key not in data:
            continue
        a = np.asarray(data[key])
        if a.dtype.kind not in "fiu" or a.ndim != 2 or min(a.shape) != 1:
            raise RecordingError(
                f"{p}: field '{key}': expected a numeric vector, but got {a.dtype} {a.shape}"
            )
        channels[key] = a.ravel().astype(float)
    consts: dict[str, float] = {}
    for key in EMPS_CONSTANTS:
        if key in data:
            a = np.asarray(data[key])
            if a.size != 1 or a.dtype.kind not in "fiu":
                raise RecordingError(f"{p}: field '{key}': expected a scalar, but got {a.shape}")
            consts[key] = float(a.ravel()[0])
    units = {k: EMPS_CHANNELS[k] for k in channels}
    cunits = {k: EMPS_CONSTANTS[k] for k in consts}
    n = channels["t"].size
    for key in sorted(data):
        if key.startswith("__") or key in EMPS_CHANNELS or key in EMPS_CONSTANTS:
            continue
        _extra(key, np.asarray(data[key]), n, channels, units, consts, cunits)
    return Recording.from_arrays(
        channels, units, source=str(p), time="t", constants=consts, constant_units=cunits,
    )
