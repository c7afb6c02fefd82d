"""The rig model's predicted drive torque (``RigModel.respond``), and the selection rule
that consults it between sets the compared channels cannot separate: a motor speed
recorded high and a pump displacement low give the same flow and pressures, but only the
displacement changes the torque the pump takes. The real rig model on short synthesised
recordings."""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis import fit, selection
from diagnosis.inputs import with_inputs
from hil.plant import load_rig
from hil.rigmodel.model import load_rig_model, synthesise_rig
from recordings import Recording

MODEL = load_rig_model()
D = load_rig().pump.displacement
TWINS = ["pump_displacement", "input_gain:speed"]


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


def _speed_recorded(rec: Recording, gain: float) -> Recording:
    """``rec`` with its motor speed recorded (1 + ``gain``) times the true one."""
    return rec.with_channels({"speed": rec["speed"] * (1.0 + gain)}, {"speed": "rad/s"})


def _torque_error(prob: fit.Problem, values: dict[str, dict[str, float]]) -> float:
    return selection.response_rms(prob, values)["torque"]


def test_the_replay_predicts_the_drive_torque_of_a_clean_recording() -> None:
    """From the recorded speed, the pump's pressures and friction and the shaft's inertia:
    within 1 % of the torque's rms as the rule compares it (moving averages; the raw
    samples differ where a torque step lands, by the recording's own drive and its
    current loop)."""
    rec = synthesise_rig({}, duration=3.0, seed=5)
    prob = fit.make_problem(MODEL, rec)
    err = _torque_error(prob, {})
    assert err < 0.01 * _rms(rec["torque"])
    vec = prob.with_initial(dict(prob.base))
    raw = MODEL.respond(vec, rec)["torque"] - rec["torque"]
    assert _rms(raw) < 0.05 * _rms(rec["torque"])
    model = with_inputs(MODEL, rec)  # the wrapper replays the corrected speed
    assert _torque_error(fit.make_problem(model, rec), {}) == pytest.approx(err, rel=1e-9)


def test_the_torque_separates_a_displacement_error_from_a_speed_recorded_low() -> None:
    """The same flow error both ways (a displacement 4 % high; a speed recorded 4 % low,
    corrected by a gain error of 0.04/0.96): the torque agrees only for the truth."""
    disp = synthesise_rig({"pump.displacement": 1.04 * D}, duration=3.0, seed=6)
    speed = _speed_recorded(synthesise_rig({}, duration=3.0, seed=6), -0.04)
    for rec, right, wrong in ((disp, {"pump_displacement": {"displacement_error": 0.04}},
                               {"input_gain:speed": {"gain_error": 0.04}}),
                              (speed, {"input_gain:speed": {"gain_error": 0.04 / 0.96}},
                               {"pump_displacement": {"displacement_error": 0.04 / 0.96}})):
        prob = fit.make_problem(with_inputs(MODEL, rec), rec)
        assert _torque_error(prob, wrong) > 2.0 * _torque_error(prob, right)


@pytest.mark.slow
def test_between_equally_supported_twins_the_one_the_torque_agrees_with_is_named() -> None:
    """Fitted, both sets are within the tie band (they are the same flow); the rule names
    the one whose torque agrees and lists the other. Without the torque the displacement
    (the textbook term) would be named both times."""
    base = synthesise_rig({}, duration=3.0, seed=7)
    cases = {"pump_displacement": synthesise_rig({"pump.displacement": 1.04 * D},
                                                 duration=3.0, seed=7),
             "input_gain:speed": _speed_recorded(base, -0.04)}
    for truth, rec in cases.items():
        prob = fit.make_problem(with_inputs(MODEL, rec), rec)
        sel = selection.select(prob, candidates=TWINS, max_effects=1, workers=1)
        assert sel.chosen.ids == (truth,), truth
        assert [f.ids for f in sel.alternatives] == [tuple(i for i in TWINS if i != truth)]
