"""FMI 2.0 co-simulation with pythonfmu: what the controller and plant FMUs share.

:class:`PeriodSlave` is a pythonfmu ``Fmi2Slave`` that steps a fixed-period model: every
communication step must be a whole number of periods (else the step fails with
:class:`FmuError`), and the model advances that many periods with the inputs held. Its
variables carry units (an SI unit with the DBC's unit as display unit, see
:mod:`eha_ctrl.fmi_units`), its parameters are the scalars of a parameter tree named by
their dotted TOML keys (arrays of numbers element by element, ``key[1]`` first), applied and
validated once when initialisation ends.

:func:`build_fmu` writes a one-line script that imports the slave class from the installed
package and hands it to ``pythonfmu``'s builder together with the parameter file, which
the FMU then carries in ``resources/``. The FMU holds no copy of the project's code: its
binary runs the class in the Python interpreter of the process that loads it, which must
have this package installed (docs/fmu.md).

This module needs the optional packages of the extra ``fmu`` (pythonfmu, fmpy).
"""

from __future__ import annotations

import math
import shutil
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import (
    Boolean,
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Slave,
    Fmi2Variability,
    FmuBuilder,
    Integer,
    Real,
)
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import ScalarVariable

from eha_ctrl.errors import EhaError
from eha_ctrl.fmi_units import unit_definitions
from eha_ctrl.paramfile import flatten, replace, unit_of

__all__ = ["FmuError", "PeriodSlave", "UnitReal", "build_fmu", "periods_in"]

T = TypeVar("T")


class FmuError(EhaError, ValueError):
    """An FMU was asked for something it cannot do (a step that is not whole periods)."""


def periods_in(step_size: float, period: float) -> int:
    """How many periods of ``period`` [s] the communication step ``step_size`` [s] is.

    >>> periods_in(0.005, 1e-3)
    5
    >>> periods_in(0.0015, 1e-3)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    eha_ctrl.fmi.FmuError: communication step [s]: expected a whole multiple ..., but got 0.0015
    """
    n = round(step_size / period)
    if n < 1 or abs(step_size - n * period) > 1e-9 * period:
        raise FmuError(f"communication step [s]: expected a whole multiple of the period "
                       f"{period} s, but got {step_size!r}")
    return int(n)


class UnitReal(Real):
    """A Real variable with a unit, a display unit and bounds in the model description;
    its start value written exactly (the shortest text that reads back bit for bit)."""

    def __init__(self, name: str, *, unit: str = "-", display: str | None = None,
                 lo: float | None = None, hi: float | None = None, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.unit = None if unit == "-" else unit
        self.display = display
        self.lo, self.hi = lo, hi

    def to_xml(self) -> Element:
        parent = ScalarVariable.to_xml(self)
        attrib: dict[str, str] = {}
        if self.unit is not None:
            attrib["unit"] = self.unit
            if self.display is not None:
                attrib["displayUnit"] = self.display
        if self.lo is not None:
            attrib["min"] = repr(float(self.lo))
        if self.hi is not None:
            attrib["max"] = repr(float(self.hi))
        if self.start is not None:
            attrib["start"] = repr(float(self.start))
        SubElement(parent, "Real", attrib)
        return parent


_VARIABILITY = {"continuous": Fmi2Variability.continuous, "discrete": Fmi2Variability.discrete}


class PeriodSlave(Fmi2Slave):
    """A fixed-period model behind the FMI 2.0 co-simulation interface (see module doc).

    Subclasses register their variables with :meth:`add` and :meth:`add_parameters`, set
    :attr:`period` [s], and implement :meth:`do_step` with :meth:`periods`.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        #: every variable's present value, by its FMI name
        self.values: dict[str, Any] = {}
        self.period = 1e-3
        self._units: dict[str, dict[str, float]] = {}
        self._param_keys: dict[str, tuple[str, int | None]] = {}  # FMI name -> (key, index)

    def resource(self, name: str) -> Path | None:
        """A file the FMU carries in ``resources/`` (None when there is none)."""
        if not self.resources:
            return None
        path = Path(self.resources) / name
        return path if path.is_file() else None

    # ------------------------------------------------------------------ variables
    def add(self, name: str, kind: type, causality: str, start: Any, *,
            unit: str = "-", display: tuple[str, float] | None = None,
            lo: float | None = None, hi: float | None = None,
            variability: str = "discrete", description: str | None = None) -> None:
        """Register variable ``name`` of Python type ``kind`` (float, int, bool) with
        causality "input", "output" or "parameter"; ``display``: (display unit, factor),
        display value = factor * value [unit]."""
        self.values[name] = start
        caus = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
                "parameter": Fmi2Causality.parameter}[causality]
        kw: dict[str, Any] = {"causality": caus, "description": description,
                              "getter": self._getter(name), "setter": self._setter(name)}
        if causality == "parameter":
            kw.update(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact)
        elif causality == "output":
            kw.update(initial=Fmi2Initial.calculated,
                      variability=_VARIABILITY[variability if kind is float else "discrete"])
        else:
            kw.update(variability=_VARIABILITY[variability if kind is float else "discrete"])
        var: ScalarVariable
        if kind is float:
            if unit != "-":
                disp = self._units.setdefault(unit, {})
                if display is not None and display[0] != unit:
                    disp[display[0]] = display[1]
            shown = display[0] if display is not None and display[0] != unit else None
            var = UnitReal(name, unit=unit, display=shown, lo=lo, hi=hi, **kw)
        elif kind is bool:
            var = Boolean(name, **kw)
        elif kind is int:
            var = Integer(name, **kw)
        else:
            raise TypeError(f"variable {name}: expected float, int or bool, but got {kind!r}")
        self.register_variable(var, nested=False)

    def _getter(self, name: str) -> Callable[[], Any]:
        values = self.values
        return lambda: values[name]

    def _setter(self, name: str) -> Callable[[Any], None]:
        values = self.values

        def put(v: Any) -> None:
            values[name] = v

        return put

    def add_parameters(self, tree: Any) -> None:
        """Every scalar of the parameter tree as an FMU parameter named by its dotted key,
        arrays of numbers element by element (``key[1]``, ``key[2]``, ...)."""
        for key, value in flatten(tree).items():
            unit = unit_of(tree, key)
            if isinstance(value, bool | int | float):
                self._param_keys[key] = (key, None)
                self.add(key, type(value), "parameter", value, unit=unit)
            elif isinstance(value, tuple) and all(type(v) is float for v in value):
                for i, v in enumerate(value):
                    name = f"{key}[{i + 1}]"
                    self._param_keys[name] = (key, i)
                    self.add(name, float, "parameter", v, unit=unit)

    def parameters(self, tree: T, *, source: str = "FMU parameters") -> T:
        """``tree`` with the parameters the importer changed, validated (unchanged: the
        same object, so that the model runs bit for bit as in-process)."""
        now = flatten(tree)
        changes: dict[str, Any] = {}
        for name, (key, index) in self._param_keys.items():
            value = self.values[name]
            if index is None:
                if _differs(value, now[key]):
                    changes[key] = value
            elif _differs(value, now[key][index]):
                seq = list(changes.get(key, now[key]))
                seq[index] = value
                changes[key] = seq
        return tree if not changes else replace(tree, changes, source=source)

    # ------------------------------------------------------------------ stepping
    def periods(self, step_size: float) -> int:
        """Whole periods in a communication step (:func:`periods_in`); 0 after logging
        the error if it is not (the step then returns False: fmi2Error)."""
        try:
            return periods_in(step_size, self.period)
        except FmuError as exc:
            self.log(f"{self.instance_name}: {exc}", status=Fmi2Status.error)
            return 0

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """The model description with the units' definitions and the period as the
        default experiment's step size."""
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=self.period)
        root = super().to_xml(model_options if model_options is not None else {})
        kids = list(root)
        at = next(i for i, e in enumerate(kids) if e.tag == "CoSimulation") + 1
        root.insert(at, unit_definitions(self._units))
        structure = root.find("ModelStructure")
        calculated = [i for i, v in enumerate(self.vars.values(), 1)
                      if v.causality == Fmi2Causality.output
                      and v.initial == Fmi2Initial.calculated]
        if structure is not None and calculated:
            initial = SubElement(structure, "InitialUnknowns")
            for i in calculated:
                SubElement(initial, "Unknown", {"index": str(i)})
        return root


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return False
    return bool(a != b)


#: the FMU's script: it imports the slave class from the installed package. pythonfmu 0.7's
#: binary runs the script again in the module's namespace at each instantiation and then
#: releases that namespace once more than it took it; one reference per run keeps it alive
#: (without it the second instance in a process fails and a freed one can crash Python).
_SCRIPT = '''"""{cls} FMU: the slave class of the installed package."""

import ctypes

ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))

from {module} import {cls}  # noqa: E402

__all__ = ["{cls}"]
'''


def build_fmu(slave: type[Fmi2Slave], out: Path, files: Mapping[str, Path]) -> Path:
    """Build ``out`` (.fmu) for the slave class; ``files``: resource name -> file to carry."""
    if out.suffix != ".fmu":
        raise FmuError(f"{out}: expected a file name ending in .fmu, but got {out.name!r}")
    with tempfile.TemporaryDirectory(prefix="eha_fmu_") as tmp:
        script = Path(tmp) / f"{slave.__name__}.py"
        script.write_text(_SCRIPT.format(module=slave.__module__, cls=slave.__name__),
                          encoding="utf-8")
        carried = []
        for name, src in files.items():
            dst = Path(tmp) / name
            shutil.copyfile(src, dst)
            carried.append(dst)
        out.parent.mkdir(parents=True, exist_ok=True)
        try:
            built = FmuBuilder.build_FMU(script, dest=out, project_files=carried)
        finally:  # the builder puts the script's folder on the path for its import
            while tmp in sys.path:
                sys.path.remove(tmp)
    return Path(built)
