"""The simulated hardware-in-the-loop rig and the tools that run the controller against it.

* :mod:`hil.plant` — the rig model: parameters (``hil/data/rig.toml``), hydraulics,
  mechanics, load cylinders with force control, sensors, the integrator and its reference;
* :mod:`hil.harness` — the controller and the rig in one process, or as processes on a bus;
* :mod:`hil.suite` — the synthetic velocity/force reversal suite: cases, metrics, report;
* :mod:`hil.cycles` — load cycles, scaling, energies, efficiency map, loss breakdown;
* :mod:`hil.faults` — fault injection, the fault matrix, fuzzing, the controller kill test;
* :mod:`hil.rigmodel` — the rig as a model for the diagnosis, and synthetic recordings;
* :mod:`hil.cli` — ``python -m hil ...``.

The device firmware models live in :mod:`firmware_model`, recordings in :mod:`recordings`,
the plant-agnostic diagnosis in :mod:`diagnosis`.
"""

import can_db.canimport  # noqa: F401  (first: python-can without its MF4 start-up import)
