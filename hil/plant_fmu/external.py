"""A user's co-simulation FMU as the plant, behind the ``Plant`` step interface.

:class:`FmuPlant` runs an FMI 2.0 co-simulation FMU (fmpy, the extra ``fmu``) and offers
``step(cmd) -> meas`` on the plant's command and sensor arrays (``firmware_model.slots``), so
that a loop written for :class:`hil.plant.Plant` drives it unchanged. A mapping file (TOML)
names the FMU's variable for each command and sensor slot::

    period = 1.0e-3                  # [s] one communication step per plant period
    [inputs]                         # plant command -> FMU input
    speed = "InvCmd_SpeedReq"        # [rad/s]
    ...
    [outputs]                        # sensor channel -> FMU output
    p_pist = "Press_Pist"            # [Pa]
    ...
    [initial]                        # FMU parameters that take a run's initial conditions
    x0 = "initial.x0"                # [m] rod position   (optional; '' = the FMU's own)
    force0 = "initial.force0"        # [N] rig force      (optional)
    [parameters]                     # FMU parameters set before initialisation (optional)
    "seed" = 3

``hil/data/plant_fmu_map.toml`` maps the project's own plant FMU (``python -m hil fmu``).
Everything is checked when the FMU is loaded: an unknown or missing key of the mapping
names the key; a variable the FMU does not have, of the wrong causality or of another unit
than the slot's SI unit names the variable. Values are SI, as the plant's arrays.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from eha_ctrl.errors import ParamError
from eha_ctrl.fmu_cli import require_fmu_extra
from eha_ctrl.paramfile import load, param
from firmware_model import slots as L

__all__ = ["DEFAULT_MAP", "FmuPlant", "InitialMap", "InputMap", "OutputMap", "PlantMap",
           "load_plant_map"]

#: the mapping of the project's own plant FMU (``python -m hil fmu``)
DEFAULT_MAP = Path(__file__).resolve().parents[1] / "data" / "plant_fmu_map.toml"


def _var(unit: str, doc: str, optional: bool = False) -> Any:
    if optional:
        return param(unit, doc=doc + " ('' = none)", default="")
    return param(unit, doc=doc)


@dataclass(frozen=True)
class InputMap:
    """The FMU input for each plant command (the unit is the slot's)."""

    speed: str = _var("rad/s", "motor speed request")
    enable: str = _var("-", "inverter enable")
    torque_limit: str = _var("N*m", "torque limit")
    i_lh_pist: str = _var("A", "LH_pist current set-point")
    i_lh_rod: str = _var("A", "LH_rod current set-point")
    diff_pist: str = _var("-", "Diff_pist")
    diff_rod: str = _var("-", "Diff_rod")
    force: str = _var("N", "rig force set-point", optional=True)


@dataclass(frozen=True)
class OutputMap:
    """The FMU output for each sensor channel the controller reads (optional ones: 0)."""

    p_pist: str = _var("Pa", "piston chamber pressure (abs)")
    p_rod: str = _var("Pa", "rod chamber pressure (abs)")
    p_A: str = _var("Pa", "pump port A pressure (abs)")
    p_B: str = _var("Pa", "pump port B pressure (abs)")
    p_acc: str = _var("Pa", "accumulator pressure (abs)")
    x: str = _var("m", "rod position")
    speed: str = _var("rad/s", "motor speed")
    torque: str = _var("N*m", "motor torque")
    inverter_state: str = _var("-", "0 disabled, 1 enabled, 2 timeout stop, 3 fault")
    diff_pist: str = _var("-", "Diff_pist feedback")
    diff_rod: str = _var("-", "Diff_rod feedback")
    f_lc: str = _var("N", "load-cell force", optional=True)
    u_dc: str = _var("V", "DC link voltage", optional=True)
    i_dc: str = _var("A", "DC link current", optional=True)
    i_lh_pist: str = _var("A", "LH_pist coil current", optional=True)
    i_lh_rod: str = _var("A", "LH_rod coil current", optional=True)


@dataclass(frozen=True)
class InitialMap:
    """The FMU parameters that take a run's initial conditions (a suite case's rod position
    and rig force); '' leaves the FMU's own."""

    x0: str = _var("m", "initial rod position", optional=True)
    force0: str = _var("N", "initial rig force", optional=True)


@dataclass(frozen=True)
class PlantMap:
    """A user's plant FMU's variables for the plant interface."""

    inputs: InputMap = param("-")
    outputs: OutputMap = param("-")
    initial: InitialMap = param("-", default=InitialMap())
    period: float = param("s", 1e-5, 0.1, doc="communication step = plant period",
                          default=1e-3)
    first_period_at_init: bool = param(
        "-", doc="the FMU runs its first period in initialisation (its outputs then are "
        "those after one period, as the project's plant FMU does): the first step() then "
        "returns them without a communication step, so the run keeps the built-in plant's "
        "timing", default=False)
    #: FMU parameter -> value, set before initialisation
    parameters: tuple[tuple[str, float | int | bool], ...] = ()


_C_SLOT = {"speed": L.C_SPEED, "enable": L.C_ENABLE, "torque_limit": L.C_TORQUE_LIMIT,
           "i_lh_pist": L.C_I_LHP, "i_lh_rod": L.C_I_LHR, "diff_pist": L.C_DIFF_PIST,
           "diff_rod": L.C_DIFF_ROD, "force": L.C_FORCE}
_FLAGS = ("enable", "diff_pist", "diff_rod")  # boolean inputs


def load_plant_map(path: str | os.PathLike[str]) -> PlantMap:
    """Load and check a mapping file (keys, units of the slots; not yet the FMU)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamError(f"{p}: cannot read the mapping file: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{p}: invalid TOML: {exc}") from None
    extra = data.pop("parameters", {})
    if not isinstance(extra, dict):
        raise ParamError(f"{p}: key 'parameters': expected a table, but got {extra!r}")
    for k, v in extra.items():
        if not isinstance(v, int | float | bool):
            raise ParamError(f"{p}: key 'parameters.{k}': expected a number or true/false, "
                             f"but got {v!r}")
    m = load(PlantMap, data, source=str(p))
    return dataclasses.replace(m, parameters=tuple(extra.items()))


class FmuPlant:
    """A co-simulation FMU stepped as the plant (see module doc).

    ``start``: FMU inputs set in initialisation (e.g. the first rig force);
    ``start_command``: a plant command array those inputs are taken from instead (e.g. the
    rig nodes' command before any frame); ``initial``: the run's initial conditions, set on
    the mapping's ``[initial]`` parameters (and the rig force input, if mapped, starts at
    ``initial.force0``).
    """

    def __init__(self, fmu: str | os.PathLike[str],
                 plant_map: PlantMap | str | os.PathLike[str] = DEFAULT_MAP,
                 *, start: dict[str, Any] | None = None, initial: Any = None,
                 start_command: np.ndarray | None = None) -> None:
        require_fmu_extra("--plant-fmu")
        from eha_ctrl.fmi_host import FmuInstance
        from hil.plant import InitialConditions

        self.map = (plant_map if isinstance(plant_map, PlantMap)
                    else load_plant_map(plant_map))
        self.period = self.map.period
        self.initial = initial if initial is not None else InitialConditions()
        inputs = {k: v for k, v in dataclasses.asdict(self.map.inputs).items() if v}
        outputs = {k: v for k, v in dataclasses.asdict(self.map.outputs).items() if v}
        parameters = dict(self.map.parameters)
        start = dict(start or {})
        if start_command is not None:
            for key, var in inputs.items():
                x = start_command[_C_SLOT[key]]
                start.setdefault(var, bool(x > 0.5) if key in _FLAGS else float(x))
        if initial is not None:
            ini = self.map.initial
            parameters.update({var: float(getattr(initial, key)) for key, var in
                               (("x0", ini.x0), ("force0", ini.force0)) if var})
            if self.map.inputs.force:
                start.setdefault(self.map.inputs.force, float(initial.force0))
        self.fmu = FmuInstance(fmu, name="plant", parameters=parameters, inputs=start)
        try:
            self._check(inputs, outputs)
            self.fmu.check([v for v in dataclasses.asdict(self.map.initial).values() if v],
                           ("parameter",))
        except BaseException:
            self.fmu.close()
            raise
        self._inputs = [(v, _C_SLOT[k], k in _FLAGS) for k, v in inputs.items()]
        self._outputs = [(v, L.MEAS_NAMES.index(k)) for k, v in outputs.items()]
        self._names = [v for v, _ in self._outputs]
        self.meas = np.zeros(L.NM)
        self.meas[L.M_INV_STATE] = 1.0
        self.time = 0.0
        self._ahead = self.map.first_period_at_init  # the FMU is a period ahead

    def _check(self, inputs: dict[str, str], outputs: dict[str, str]) -> None:
        from eha_ctrl.fmi_host import FmuLoadError

        self.fmu.check(inputs.values(), ("input",))
        self.fmu.check(outputs.values(), ("output",))
        units = {v.name: v.unit for v in self.fmu.description.modelVariables}
        for cls, table in ((InputMap, inputs), (OutputMap, outputs)):
            want = {f.name: f.metadata["unit"] for f in dataclasses.fields(cls)}
            for key, var in table.items():
                got = units.get(var)
                if got is not None and want[key] != "-" and got != want[key]:
                    raise FmuLoadError(f"{self.fmu.path.name}: variable {var!r} for "
                                       f"'{key}': expected unit {want[key]}, but got {got}")

    def step(self, cmd: np.ndarray) -> np.ndarray:
        """Advance one period under the command array; the sensor array after it. With
        ``first_period_at_init`` the first call only returns the outputs after the period
        the FMU ran in initialisation (on its start inputs)."""
        if self._ahead:
            self._ahead = False
        else:
            self.fmu.set({var: (cmd[slot] > 0.5) if flag else float(cmd[slot])
                          for var, slot, flag in self._inputs})
            self.fmu.step(self.period)
        self.time += self.period
        return self.measure()

    def measure(self) -> np.ndarray:
        """The sensor array of the FMU's present outputs (after initialisation: the
        start's measurement, which the project's plant FMU takes after its first period)."""
        got = self.fmu.get(self._names)
        m = self.meas
        for var, idx in self._outputs:
            m[idx] = float(got[var])
        return m

    def close(self) -> None:
        """Terminate and free the FMU."""
        self.fmu.close()
