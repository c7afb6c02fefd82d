"""The names other packages import from the plant's former compiled core.

The compiled plant lives in modules of one concern each: :mod:`hil.plant.state`
(chamber volumes, pressures, stored energy), :mod:`hil.plant.rhs`,
:mod:`hil.plant.linalg`, :mod:`hil.plant.integrator`, :mod:`hil.plant.rig_control`,
:mod:`hil.plant.sensors`, :mod:`hil.plant.devices` and :mod:`hil.plant.period`.
This module re-exports exactly the names imported from ``hil.plant.core`` outside
``hil.plant``:

- ``chamber_volumes`` and ``pressures`` (from :mod:`hil.plant.state`), imported by
  ``hil.cycles.energy``.
"""

from __future__ import annotations

from hil.plant.state import chamber_volumes, pressures

__all__ = ["chamber_volumes", "pressures"]
