"""Load cycles: shipped and user-measured data, the scaling onto a rig, runs and metrics."""

from hil.cycles.loader import BUILTIN, load_builtin, load_cycle
from hil.cycles.model import LoadCycle

__all__ = ["BUILTIN", "LoadCycle", "load_builtin", "load_cycle"]
