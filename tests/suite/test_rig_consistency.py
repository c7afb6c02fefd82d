"""The controller's shipped actuator model agrees with the simulated reference rig."""

from __future__ import annotations

import pytest

from eha_ctrl.params import load_params
from hil.harness.closed_loop import actuator_from_rig


def test_shipped_actuator_section_matches_the_reference_rig() -> None:
    shipped = load_params().actuator
    derived = actuator_from_rig().actuator
    for name in ("bore", "rod", "stroke", "dead_volume", "bulk_modulus", "displacement",
                 "pump_leakage", "max_speed", "peak_torque", "power_limit", "lh_rated_flow",
                 "lh_rated_dp", "lh_current_crack", "lh_current_full", "lh_current_peak",
                 "lh_time_constant", "diff_switch_time", "coulomb", "viscous"):
        assert getattr(shipped, name) == pytest.approx(getattr(derived, name)), name
    assert shipped.moving_mass == pytest.approx(derived.moving_mass, rel=0.02)
