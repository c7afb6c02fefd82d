"""Run an FMI 2.0 co-simulation FMU by variable name with fmpy (the extra ``fmu``).

:class:`FmuInstance` instantiates an FMU, sets parameters and inputs in initialisation
mode, and then steps it by name: ``set`` and ``get`` take the model description's
variable names, grouped by type into one FMI call each. An unknown name is an
:class:`~eha_ctrl.fmi.FmuError` naming the variable and the FMU.

The co-simulation of the controller FMU against the plant FMU in docs/fmu.md uses it.

A pythonfmu FMU runs its slave class in this process's interpreter. Before the first FMU
call the host loads the native libraries that the project's slaves pull in at run time
(scipy's BLAS and LAPACK, which numba loads when the plant's compiled code is first
typed; see :func:`preload`): loaded for the first time from inside the FMU's
``fmi2Instantiate``/``fmi2ExitInitializationMode``, they left the heap corrupted, and
about one co-simulation process in ten aborted at exit ("corrupted double-linked list" in
libgfortran's exit handler); loaded before, none of 100 did.
"""

from __future__ import annotations

import importlib
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from eha_ctrl.errors import EhaError

__all__ = ["FmuInstance", "FmuLoadError", "preload"]

#: modules with native libraries the project's FMU slaves load at run time (see module doc)
PRELOAD = ("scipy.linalg",)


class FmuLoadError(EhaError, ValueError):
    """An FMU or one of its variables is not what was expected (the variable is named)."""


def preload(modules: Sequence[str] = PRELOAD) -> None:
    """Import ``modules`` in the host, outside any FMU call; one that is not installed is
    skipped (an FMU that needs it fails on its own, naming it)."""
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            pass


class FmuInstance:
    """One instance of a co-simulation FMU, stepped by the caller (see module doc)."""

    def __init__(self, path: str | os.PathLike[str], *, name: str = "instance",
                 parameters: Mapping[str, Any] | None = None,
                 inputs: Mapping[str, Any] | None = None, start_time: float = 0.0) -> None:
        self.path = Path(path)
        md = read_model_description(str(self.path))
        if md.coSimulation is None:
            raise FmuLoadError(f"{self.path}: expected a co-simulation FMU, but got none")
        self.description = md
        #: variable name -> (type, value reference, causality)
        self.variables: dict[str, tuple[str, int, str]] = {
            v.name: (v.type, v.valueReference, v.causality) for v in md.modelVariables}
        preload()
        self._dir = extract(str(self.path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate()
        self.time = start_time
        try:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
            self.set(parameters or {}, causality=("parameter",))
            self.set(inputs or {})
            self.fmu.exitInitializationMode()
        except BaseException:
            self.close()
            raise

    def check(self, names: Iterable[str], causality: Sequence[str]) -> None:
        """FmuLoadError unless every name is a variable of that causality."""
        for n in names:
            got = self.variables.get(n)
            if got is None:
                raise FmuLoadError(f"{self.path.name}: expected a variable of the FMU, but "
                                   f"got {n!r}")
            if got[2] not in causality:
                raise FmuLoadError(f"{self.path.name}: variable {n!r}: expected causality "
                                   f"{' or '.join(causality)}, but got {got[2]}")

    def set(self, values: Mapping[str, Any], *, causality: Sequence[str] = ("input",)) -> None:
        """Set variables by name (one FMI call per type)."""
        self.check(values, causality)
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for n, x in values.items():
            kind, vr, _ = self.variables[n]
            refs, vals = groups.setdefault(kind, ([], []))
            refs.append(vr)
            vals.append(x)
        for kind, (refs, vals) in groups.items():
            if kind == "Real":
                self.fmu.setReal(refs, [float(x) for x in vals])
            elif kind == "Integer":
                self.fmu.setInteger(refs, [int(x) for x in vals])
            elif kind == "Boolean":
                self.fmu.setBoolean(refs, [bool(x) for x in vals])
            else:
                raise FmuLoadError(f"{self.path.name}: expected Real, Integer or Boolean "
                                   f"variables, but got {kind}")

    def get(self, names: Sequence[str]) -> dict[str, Any]:
        """The present values of the named variables."""
        self.check(names, ("output", "input", "parameter", "local"))
        by: dict[str, list[str]] = {}
        for n in names:
            by.setdefault(self.variables[n][0], []).append(n)
        out: dict[str, Any] = {}
        for kind, ns in by.items():
            refs = [self.variables[n][1] for n in ns]
            if kind == "Real":
                got: list[Any] = list(self.fmu.getReal(refs))
            elif kind == "Integer":
                got = list(self.fmu.getInteger(refs))
            else:
                got = [bool(b) for b in self.fmu.getBoolean(refs)]
            out.update(zip(ns, got, strict=True))
        return out

    def step(self, h: float) -> None:
        """One communication step of ``h`` [s] from the present time."""
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def close(self) -> None:
        """Terminate and free the instance, remove the extracted files."""
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an instance that failed may refuse; free it anyway
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
