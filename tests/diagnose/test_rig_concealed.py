"""Concealed effects on the simulated rig that need their own profile or replay.

Each recording comes from the truth rig (rig mode, sensor noise and quantisation on)
with one effect hidden: small per sample or present in one regime only. The tool must
name it, recover its main parameter within 15 % and improve the fit. Candidate lists are
short (the effect and its closest rivals) to keep the tests fast.
"""

from __future__ import annotations

import pytest

from diagnosis.diagnosis import Diagnosis, diagnose
from diagnosis.effects import REGISTRY
from diagnosis.model import full_vector
from hil.rigmodel.model import RigProfile, load_rig_model, synthesise_rig


def _named_and_recovered(d: Diagnosis, effect_id: str, truth: float,
                         channels: tuple[str, ...] = ("p_pist", "p_rod", "x")) -> None:
    chosen = d.selection.chosen
    assert chosen.ids == (effect_id,), f"named {chosen.ids}"
    main = REGISTRY.get(effect_id).main
    assert chosen.values[effect_id][main] == pytest.approx(truth, rel=0.15)
    assert chosen.heldout_gain_pct >= 2.0
    for c in channels:
        assert d.after.errors[c] < d.before.errors[c], c


# Diff_rod open under a pushing force: the differential flow (A_pist - A_ann)*v goes in
# and out of the accumulator; 0.2 m of stroke from 5 bar swings it by about a fifth of its
# gas volume, without emptying it
DIFF_ROD = RigProfile(diff_rod=True, speed=450.0, speed_frequency=0.2, force=-6000.0,
                      force_amplitude=3000.0, x0=0.05, p_acc0=5e5)
# effect id -> (rig key, truth value, truth of the main parameter)
ACCUMULATOR_CASES = {
    "accumulator_precharge": ("accumulator.precharge", 2.5e5, 0.5e5),
    "accumulator_polytropic": ("accumulator.polytropic", 1.2, -0.2),
}


@pytest.mark.slow
@pytest.mark.parametrize("effect_id", sorted(ACCUMULATOR_CASES))
def test_hidden_accumulator_effect_is_found(effect_id: str) -> None:
    # a precharge error and an exponent error both change the gas spring's stiffness;
    # over this swing the held-out part supports both about equally, the curvature of
    # p(V) (training BIC) tells them apart
    key, value, truth = ACCUMULATOR_CASES[effect_id]
    rec = synthesise_rig({key: value}, duration=5.0, seed=4, profile=DIFF_ROD)
    d = diagnose(load_rig_model(), rec, candidates=[*sorted(ACCUMULATOR_CASES), "entrained_air"],
                 max_effects=1)
    _named_and_recovered(d, effect_id, truth, ("p_rod", "p_B", "p_acc"))
    twin = next(i for i in ACCUMULATOR_CASES if i != effect_id)
    other = next(f for f in d.selection.singles if f.ids == (twin,))
    assert other.bic > d.selection.chosen.bic + 10.0


def test_commanded_replay_has_the_drive_effects_and_the_measured_one_not() -> None:
    measured = {e.id for e in REGISTRY.for_model(load_rig_model())}
    commanded = {e.id for e in REGISTRY.for_model(load_rig_model(drives="commanded"))}
    # the measured speed and coil currents already carry the drives' lag and latency
    assert not {"motor_lag", "valve_dead_time"} & measured
    assert {"motor_lag", "valve_dead_time"} <= commanded
    assert commanded - measured == {"motor_lag", "valve_dead_time"}
    model = load_rig_model(drives="commanded")
    assert "speed" in model.outputs and "cmd_speed" in model.inputs


@pytest.mark.slow
def test_clean_recording_names_nothing_in_the_commanded_replay() -> None:
    model = load_rig_model(drives="commanded")
    rec = synthesise_rig({}, duration=2.0, seed=8, valve_period=1.0)
    out = model.simulate(full_vector(model), rec)
    assert abs(out["speed"] - rec["speed"]).max() < 0.01 * abs(rec["speed"]).max()
    d = diagnose(model, rec, candidates=["motor_lag", "valve_dead_time"], max_effects=1)
    assert d.selection.nothing_missing, f"named {d.selection.chosen.ids}"


@pytest.mark.slow
def test_hidden_valve_dead_time_is_found_from_the_commands() -> None:
    # the valve driver acts 15 ms late; the tool sees the controller's valve commands, and
    # the mismatch is around valve switching only
    model = load_rig_model(drives="commanded")
    rec = synthesise_rig({"lh_valve.dead_time": 0.015}, duration=3.0, seed=4, valve_period=1.0)
    d = diagnose(model, rec, candidates=["valve_dead_time", "valve_lag", "cylinder_leakage"],
                 max_effects=1)
    _named_and_recovered(d, "valve_dead_time", 0.015)
    assert d.updated.rig.lh_valve.dead_time == pytest.approx(0.015, rel=0.15)  # type: ignore[attr-defined]


@pytest.mark.slow
def test_hidden_motor_speed_lag_is_found_from_the_speed_request() -> None:
    # a 5 ms filter on the speed request: about 1.5 % NRMSE on pressures and speed before
    model = load_rig_model(drives="commanded")
    rec = synthesise_rig({"inverter.speed_lag": 0.005}, duration=3.0, seed=4)
    d = diagnose(model, rec, candidates=["motor_lag", "valve_lag", "cylinder_leakage"],
                 max_effects=1)
    _named_and_recovered(d, "motor_lag", 0.005)
    assert d.after.errors["speed"] < 0.2 * d.before.errors["speed"]


@pytest.mark.slow
def test_hidden_check_valve_cracking_is_found_at_high_inflow() -> None:
    # beside each LH valve a check valve lets oil into the chamber above its cracking
    # pressure; at high inflow it takes part of the flow, so a doubled cracking pressure
    # (0.3 -> 0.6 bar) shows in the valve-block pressure drop at high speed only
    rec = synthesise_rig({"check_valve.cracking": 0.6e5}, duration=5.0, seed=4,
                         profile=DIFF_ROD)
    d = diagnose(load_rig_model(), rec, candidates=["check_valve_cracking", "pipe_loss"],
                 max_effects=1)
    _named_and_recovered(d, "check_valve_cracking", 0.3e5, ("p_pist", "p_rod", "p_A"))


# as DIFF_ROD, with the load swinging from -11.5 to -1.5 kN
LOAD_SWING = RigProfile(diff_rod=True, speed=450.0, speed_frequency=0.2, force=-6500.0,
                        force_amplitude=5000.0, x0=0.05, p_acc0=5e5)


@pytest.mark.slow
def test_hidden_rig_compliance_is_found_in_the_sensed_position() -> None:
    # a 33 N/um coupling between rod and crossbeam: the crossbeam, where the position is
    # sensed, stands 0.05 to 0.35 mm off the rod as the load varies (0.15 % NRMSE on x)
    rec = synthesise_rig({"rig.compliance": 3e-8}, duration=5.0, seed=4, profile=LOAD_SWING)
    d = diagnose(load_rig_model(), rec,
                 candidates=["rig_compliance", "sensor_gain", "cylinder_leakage"], max_effects=1)
    _named_and_recovered(d, "rig_compliance", 3e-8, ("x",))
    assert d.after.errors["x"] < 0.5 * d.before.errors["x"]
    assert d.updated.rig.rig.compliance == pytest.approx(3e-8, rel=0.15)  # type: ignore[attr-defined]


@pytest.mark.slow
def test_hidden_position_sensor_offset_is_found_through_the_chamber_volumes() -> None:
    # unlike the EMPS axis, the rig's dynamics depend on the absolute position: the
    # chamber volumes set the hydraulic stiffness. A sensor reading 10 mm high (the rod is
    # 10 mm further in than it reads) shows as a position error of about 15 um that
    # follows the load (0.015 % NRMSE on x before)
    rec = synthesise_rig({}, duration=5.0, seed=4, profile=LOAD_SWING, sensor=(0.01, 0.0, 0.0))
    d = diagnose(load_rig_model(), rec,
                 candidates=["sensor_offset", "sensor_gain", "rig_compliance"], max_effects=1)
    _named_and_recovered(d, "sensor_offset", 0.01, ("x",))
    assert d.updated.sensor[0] == pytest.approx(0.01, rel=0.15)  # type: ignore[attr-defined]
    clean = synthesise_rig({}, duration=5.0, seed=4, profile=LOAD_SWING)
    d = diagnose(load_rig_model(), clean, candidates=["sensor_offset", "rig_compliance"],
                 max_effects=1)
    assert d.selection.nothing_missing, f"named {d.selection.chosen.ids}"
