"""The model interface, the effect library and the EMPS model file."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from diagnosis import emps
from diagnosis.effects import REGISTRY
from diagnosis.model import (
    Effect,
    Param,
    Registry,
    Signature,
    check_vector,
    compose,
    full_vector,
    supports,
)
from eha_ctrl.errors import ParamError

REQUIRED = [
    "coulomb_friction", "stribeck_friction", "asymmetric_friction", "viscous_friction",
    "extra_mass", "force_offset", "valve_lag", "valve_dead_time", "motor_lag", "pump_leakage",
    "cylinder_leakage", "entrained_air", "check_valve_cracking", "pipe_loss",
    "accumulator_precharge", "accumulator_polytropic", "sensor_offset", "sensor_gain",
    "sensor_lag", "rig_compliance",
]
MECHANICAL = {"coulomb_friction", "stribeck_friction", "asymmetric_friction", "viscous_friction",
              "extra_mass", "force_offset", "sensor_offset", "sensor_gain", "sensor_lag"}


def test_library_has_every_required_effect_with_units_and_signature() -> None:
    for eid in REQUIRED:
        e = REGISTRY.get(eid)
        assert e.params and all(p.unit for p in e.params)
        assert e.signature.regime and e.signature.regressor and e.enters
        assert all(p.lo <= p.value <= p.hi for p in e.params)


def test_emps_supports_exactly_the_mechanical_and_sensor_effects() -> None:
    model = emps.load_model()
    assert {e.id for e in REGISTRY.for_model(model)} == MECHANICAL


def test_param_out_of_bounds_names_unit_and_bound() -> None:
    with pytest.raises(ParamError, match=r"'Fc' \[N\]: expected 0.0 <= value <= 10.0, but got -1"):
        Param("Fc", -1.0, "N", 0.0, 10.0)


def test_registry_refuses_duplicates_and_unknown_ids() -> None:
    reg = Registry()
    e = REGISTRY.get("force_offset")
    reg.register(e)
    with pytest.raises(ParamError, match="expected a new id"):
        reg.register(e)
    with pytest.raises(ParamError, match="expected an id in"):
        reg.get("no_such_effect")


def test_compose_adds_contributions_to_slots() -> None:
    model = emps.load_model()
    vec = compose(model, [REGISTRY.get("coulomb_friction"), REGISTRY.get("force_offset")],
                  {"coulomb_friction": {"Fc": 12.0}, "force_offset": {"F0": -2.0}})
    assert vec["coulomb_pos"] == vec["coulomb_neg"] == 12.0
    assert vec["force_offset"] == -2.0
    assert vec["M"] == pytest.approx(95.11)
    with pytest.raises(ParamError, match="unknown parameters"):
        compose(model, [REGISTRY.get("force_offset")], {"force_offset": {"F1": 1.0}})
    with pytest.raises(ParamError, match="uses"):
        compose(model, [REGISTRY.get("valve_lag")], {"valve_lag": {"tau": 0.01}})


def test_vector_keys_are_checked() -> None:
    model = emps.load_model()
    vec = full_vector(model)
    check_vector(model, vec)
    with pytest.raises(ParamError, match="expected a key in"):
        full_vector(model, {"mas": 1.0})
    bad = dict(vec)
    del bad["force_offset"]
    with pytest.raises(ParamError, match=r"missing \['force_offset'\]"):
        check_vector(model, bad)


@pytest.fixture
def user_effect() -> Iterator[Effect]:
    eff = Effect(
        id="cable_drag", title="cable carrier drag",
        params=(Param("Fd", 0.0, "N", 0.0, 100.0),), slots=frozenset({"force_offset"}),
        contribute=lambda v: {"force_offset": v["Fd"]}, enters="constant drag",
        signature=Signature("all", "1"), main="Fd",
    )
    REGISTRY.register(eff)
    yield eff
    del REGISTRY.effects[eff.id]


def test_a_user_effect_on_existing_slots_is_offered_without_other_changes(
        user_effect: Effect) -> None:
    model = emps.load_model()
    assert supports(model, user_effect)
    assert user_effect in REGISTRY.for_model(model)


def test_model_file_round_trip(tmp_path: Path) -> None:
    model = emps.load_model().with_effects({"coulomb_friction": {"Fc": 20.0}})
    model = model.with_params({"M": 90.0})
    f = tmp_path / "m.toml"
    f.write_text(model.to_toml())
    back = emps.load_model(f)
    assert back.p.axis.mass == 90.0
    assert dict(back.effects) == {"coulomb_friction": {"Fc": 20.0}}
    assert back.slots["coulomb_pos"] == 20.0
    f.write_text(model.to_toml().replace("Fc = 20.0", "Fc = -5.0"))
    with pytest.raises(ParamError, match=r"effects.coulomb_friction.Fc' \[N\]: expected 0.0"):
        emps.load_model(f)
    f.write_text(model.to_toml() + "\n[effects.valve_lag]\ntau = 0.01\n")
    with pytest.raises(ParamError, match="expected an effect the EMPS model supports"):
        emps.load_model(f)
    with pytest.raises(ParamError, match="expected a parameter in"):
        model.with_params({"K": 1.0})


def test_effects_already_in_the_model_are_part_of_its_nominal_vector() -> None:
    base = emps.load_model()
    m2 = base.with_effects({"force_offset": {"F0": 3.0}})
    assert full_vector(m2)["force_offset"] == 3.0
    m3 = m2.with_effects({"force_offset": {"F0": 1.0}})
    assert full_vector(m3)["force_offset"] == 4.0
    assert np.isfinite(full_vector(base)["M"])
