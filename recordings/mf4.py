"""MDF4 (``.mf4``) recordings, read with asammdf."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from eha_ctrl.errors import RecordingError
from recordings.core import Recording


def from_mf4(path: str | os.PathLike[str], *, raster: float | None = None) -> Recording:
    """Load every numeric channel of an MF4 file onto one time base.

    All channels must share one time base, unless ``raster`` [s] is given: then they
    are resampled onto a common grid of that period (asammdf's ``resample``). Units come
    from the channel's unit field; a channel without a unit raises RecordingError.
    """
    from asammdf import MDF

    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: expected a readable .mf4 file, but it does not exist")
    try:
        mdf = MDF(str(p))
    except Exception as exc:  # asammdf raises many types for a damaged file
        raise RecordingError(f"{p}: expected an MDF4 file, but got: {exc}") from None
    try:
        if raster is not None:
            mdf = mdf.resample(raster)
        channels: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}
        t_ref: np.ndarray | None = None
        for name in sorted(n for n in mdf.channels_db if n not in ("t", "time")):
            try:
                sig = mdf.get(name)
            except Exception as exc:
                raise RecordingError(f"{p}: field '{name}': cannot read: {exc}") from None
            if sig.samples.dtype.kind not in "fiub":
                continue
            ts = np.asarray(sig.timestamps, dtype=float)
            if t_ref is None:
                t_ref = ts
            elif ts.shape != t_ref.shape or not np.allclose(ts, t_ref, rtol=0, atol=1e-9):
                raise RecordingError(
                    f"{p}: field '{name}': expected the common time base of {t_ref.size} samples, "
                    f"but got {ts.size} samples at other times (pass raster=)"
                )
            unit = (sig.unit or "").strip()
            if not unit:
                raise RecordingError(f"{p}: field '{name}': expected a unit, but got none")
            channels[name] = np.asarray(sig.samples, dtype=float)
            units[name] = unit
    finally:
        mdf.close()
    if t_ref is None:
        raise RecordingError(f"{p}: expected numeric channels, but got none")
    channels["t"] = t_ref
    units["t"] = "s"
    return Recording.from_arrays(channels, units, source=str(p), time="t")
