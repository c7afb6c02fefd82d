"""Every field of the controller's shipped actuator model agrees with the reference rig.

``src/eha_ctrl/data/controller.toml`` ``[actuator]`` copies values of the simulated rig's
``hil/data/rig.toml``. Both files are read as TOML here (the controller never imports the
rig): :data:`RIG_OF` maps each controller key to the rig keys it comes from (summed) and
the factor to the controller's unit; :data:`NO_COUNTERPART` names the keys the rig has no
value for, with the reason. A key in neither is an error, so a new actuator field must be
added to one of them.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RIG_TOML = ROOT / "hil" / "data" / "rig.toml"

#: controller key -> (rig keys "section.key", summed; factor rig unit -> controller unit)
RIG_OF: dict[str, tuple[tuple[str, ...], float]] = {
    "bore": (("cylinder.bore",), 1.0),  # [m]
    "rod": (("cylinder.rod",), 1.0),  # [m]
    "stroke": (("cylinder.stroke",), 1.0),  # [m]
    "dead_volume": (("cylinder.dead_volume",), 1.0),  # [m^3] per chamber
    # [kg] everything that moves with the rod: piston and rod, crossbeam and load rods
    "moving_mass": (("cylinder.piston_mass", "rig.moving_mass"), 1.0),
    "bulk_modulus": (("oil.bulk_modulus",), 1.0),  # [Pa]
    # [N] one Coulomb level: the mean of the rig's two directions
    "coulomb": (("friction.coulomb_pos", "friction.coulomb_neg"), 0.5),
    "viscous": (("friction.viscous",), 1.0),  # [N*s/m]
    "displacement": (("pump.displacement",), 1.0),  # [m^3/rev]
    "pump_leakage": (("pump.leakage",), 1.0),  # [m^3/(s*Pa)]
    "max_speed": (("inverter.max_speed",), 1.0),  # [rpm] the drive's limit (below the pump's)
    "peak_torque": (("inverter.peak_torque",), 1.0),  # [N*m]
    "power_limit": (("inverter.power_limit",), 1.0),  # [W]
    "rotor_inertia": (("inverter.inertia",), 1.0),  # [kg*m^2] rotor + pump
    "pump_friction_torque": (("pump.friction_torque",), 1.0),  # [N*m]
    "pump_pressure_torque": (("pump.pressure_torque",), 1.0),  # [N*m/Pa]
    "pump_viscous_torque": (("pump.viscous_torque",), 1.0),  # [N*m*s/rad]
    "lh_rated_flow": (("lh_valve.rated_flow",), 1.0),  # [m^3/s]
    "lh_rated_dp": (("lh_valve.rated_dp",), 1.0),  # [Pa]
    "lh_current_crack": (("lh_valve.current_crack",), 1.0),  # [A]
    "lh_current_full": (("lh_valve.current_full",), 1.0),  # [A]
    "lh_current_peak": (("lh_valve.current_max",), 1.0),  # [A]
    "lh_time_constant": (("lh_valve.time_constant",), 1.0),  # [s]
    "diff_switch_time": (("diff_valve.switch_time",), 1.0),  # [s]
    "check_cracking": (("check_valve.cracking",), 1.0),  # [Pa]
}

#: controller keys without a rig value, and why
NO_COUNTERPART: dict[str, str] = {
    "speed_time_constant": "a first-order fit of the closed speed loop's settling (the rig "
                           "models the loop itself: inverter inertia, speed_kp, speed_ki)",
}


def _controller_actuator() -> dict[str, float]:
    text = resources.files("eha_ctrl").joinpath("data/controller.toml").read_text("utf-8")
    return tomllib.loads(text)["actuator"]


def _rig() -> dict[str, dict[str, float]]:
    return tomllib.loads(RIG_TOML.read_text(encoding="utf-8"))


def _rig_value(rig: dict[str, dict[str, float]], keys: tuple[str, ...], factor: float) -> float:
    total = 0.0
    for key in keys:
        section, _, name = key.partition(".")
        assert name in rig.get(section, {}), f"rig.toml: expected key {key}, but got none"
        total += float(rig[section][name])
    return total * factor


def test_every_actuator_key_has_a_rig_counterpart_or_a_reason() -> None:
    keys = set(_controller_actuator())
    unlisted = keys - set(RIG_OF) - set(NO_COUNTERPART)
    assert not unlisted, f"expected every [actuator] key in RIG_OF or NO_COUNTERPART, but " \
                         f"got {sorted(unlisted)}"
    stale = (set(RIG_OF) | set(NO_COUNTERPART)) - keys
    assert not stale, f"expected only keys of [actuator], but got {sorted(stale)}"
    assert not set(RIG_OF) & set(NO_COUNTERPART)


@pytest.mark.parametrize("key", sorted(RIG_OF))
def test_actuator_value_equals_the_rig_value(key: str) -> None:
    keys, factor = RIG_OF[key]
    got = float(_controller_actuator()[key])
    want = _rig_value(_rig(), keys, factor)
    assert got == pytest.approx(want, rel=1e-12), \
        f"controller.toml [actuator] {key}: expected {want!r} (rig.toml {' + '.join(keys)}), " \
        f"but got {got!r}"
