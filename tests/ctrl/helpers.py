"""Shared helpers of the controller tests: parameters and sensor records."""

from __future__ import annotations

from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.types import Sensors

P: ControllerParams = load_params()
BAR = 1e5


def sensors(**kw: float) -> Sensors:
    """A plausible, fresh sensor record at rest (3 bar everywhere), with overrides."""
    base = Sensors(p_pist=3 * BAR, p_rod=3 * BAR, p_a=3 * BAR, p_b=3 * BAR, p_acc=3 * BAR,
                   x=0.15)
    return base._replace(**kw)
