"""Drive backends: the inverter and valve-driver protocols, chosen by name from a table.

A backend implements :class:`~eha_ctrl.drives.base.DriveBackend` (python-can's
swappable-backend idea): ``feed(msg, now)``, ``feedback(now)``, ``send(cmd, now)``,
``start(now)``, ``stop()``, ``poll(now)``, ``ready`` / ``error`` (start-up done / why it
failed). :class:`eha_ctrl.loop.BusIO` takes a backend factory ``f(io) -> backend`` as
``inverter=`` / ``valves=``. A backend's ``feed`` returns the logical input name a frame
stands for (``"INV_Status"``, ``"VALVE_Status"``) when it completes a period, so that
``ControlLoop.on_message_lockstep`` waits for the backend's frames.

:data:`INVERTERS` and :data:`VALVES` name every backend: name -> (module, class), the
module imported only when the backend is selected (:func:`backend_class`), as python-can's
``BACKENDS``. A backend that needs an optional package names it in :data:`EXTRAS`;
selecting it without the package raises :class:`~eha_ctrl.errors.MissingDependencyError`.

- :mod:`.own`: the project's own protocol (``eha.dbc``), the default;
- :mod:`.cia402`: CANopen CiA 402 drive (NMT, SDO configuration, power state machine,
  PDOs, heartbeat consumer; needs ``canopen``), with :mod:`.cia402_config`,
  :mod:`.cia402_power` and :mod:`.cia402_sdo`;
- :mod:`.mapping`: the TOML mapping of the logical valve signals onto a vendor DBC, and
  its validation; :mod:`.mapped`: the valve backend driven by such a mapping;
- :mod:`.startup`: the start-up before the loop; :mod:`.buses`: several buses read as one.
"""

from __future__ import annotations

import importlib

from eha_ctrl.drives.base import (
    DriveBackend,
    DriveFeedback,
    DriveSettings,
    InverterFactory,
    ValveFactory,
    ValveFeedback,
)
from eha_ctrl.drives.cia402_config import Cia402Config
from eha_ctrl.drives.mapped import MappedValves, mapped_factory
from eha_ctrl.drives.mapping import ValveMapping, load_mapping
from eha_ctrl.drives.startup import backends_ready, start_backends
from eha_ctrl.errors import DriveError, MissingDependencyError

__all__ = [
    "EXTRAS",
    "INVERTERS",
    "VALVES",
    "Cia402Config",
    "DriveBackend",
    "DriveError",
    "DriveFeedback",
    "DriveSettings",
    "MappedValves",
    "ValveFeedback",
    "ValveMapping",
    "backend_class",
    "backends_ready",
    "inverter_factory",
    "load_mapping",
    "mapped_factory",
    "start_backends",
    "valve_factory",
]

#: inverter backends: name -> (module, class)
INVERTERS: dict[str, tuple[str, str]] = {
    "own": ("eha_ctrl.drives.own", "OwnInverter"),
    "cia402": ("eha_ctrl.drives.cia402", "Cia402Inverter"),
}
#: valve-driver backends: name -> (module, class)
VALVES: dict[str, tuple[str, str]] = {
    "own": ("eha_ctrl.drives.own", "OwnValves"),
    "mapped": ("eha_ctrl.drives.mapped", "MappedValves"),
}
#: backends that need an optional package: name -> (package, pip extra of eha-ctrl)
EXTRAS: dict[str, tuple[str, str]] = {"cia402": ("canopen", "canopen")}

_TABLES = {"inverter": INVERTERS, "valves": VALVES}


def backend_class(kind: str, name: str) -> type[DriveBackend]:
    """The backend class ``name`` of ``kind`` ("inverter" or "valves"), its module
    imported now.

    Raises :class:`~eha_ctrl.errors.DriveError` for an unknown name and
    :class:`~eha_ctrl.errors.MissingDependencyError` when the backend's optional package
    is not installed.
    """
    table = _TABLES.get(kind)
    if table is None:
        raise DriveError(f"drives: expected a kind in {sorted(_TABLES)}, but got {kind!r}")
    if name not in table:
        raise DriveError(f"drives: expected a {kind} backend in {sorted(table)}, but got "
                         f"{name!r}")
    module, cls = table[name]
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        pkg, extra = EXTRAS.get(name, ("", ""))
        if pkg and (exc.name or "").split(".")[0] == pkg:
            raise MissingDependencyError(
                f"--{kind} {name}: needs the optional package {pkg}: "
                f"pip install 'eha-ctrl[{extra}]'") from None
        raise
    got: type[DriveBackend] = getattr(mod, cls)
    return got


def inverter_factory(name: str, settings: DriveSettings) -> InverterFactory:
    """The factory of inverter backend ``name`` for ``settings`` (see :data:`INVERTERS`)."""
    return backend_class("inverter", name).from_settings(settings)


def valve_factory(name: str, settings: DriveSettings) -> ValveFactory:
    """The factory of valve-driver backend ``name`` for ``settings`` (see :data:`VALVES`)."""
    return backend_class("valves", name).from_settings(settings)
