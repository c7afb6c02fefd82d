"""Load cycles: shipped and user-measured data, the scaling onto a rig, runs and metrics.

* :mod:`hil.cycles.model`, :mod:`hil.cycles.loader`, :mod:`hil.cycles.synth` — the load
  cycle, CSV loading and the shipped cycles' synthesis;
* :mod:`hil.cycles.scaling` — the four-step scaling onto a rig;
* :mod:`hil.cycles.runner` — a scaled cycle run closed or open loop, and its evaluation;
* :mod:`hil.cycles.openloop` — valve-sequencing command profiles (no controller);
* :mod:`hil.cycles.metrics`, :mod:`hil.cycles.energy` — tracking metrics; boundary
  energies, efficiencies, dissipation ratio and the loss breakdown (EHA and load rig);
* :mod:`hil.cycles.effmap` — the quasi-stationary efficiency map;
* :mod:`hil.cycles.plots` — the figures;
* :mod:`hil.cycles.cli` — the commands ``cycle``, ``losses``, ``efficiency-map``, with
  :mod:`hil.cycles.cli_tables` (``grid``, ``energy-table``) and what they share in
  :mod:`hil.cycles.cli_common`.
"""

from hil.cycles.loader import BUILTIN, load_builtin, load_cycle
from hil.cycles.model import LoadCycle

__all__ = ["BUILTIN", "LoadCycle", "load_builtin", "load_cycle"]
