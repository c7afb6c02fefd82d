"""The EMPS closed-loop model: analytic oracles and the real data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from diagnosis import emps
from diagnosis.model import full_vector
from eha_ctrl.errors import RecordingError
from recordings import Recording, from_emps_mat

EMPS = Path("/work/shared/data/emps/DATA_EMPS.mat")


def _hold(n: int, q: float, fext: float) -> Recording:
    t = np.arange(n) * 1e-3
    return Recording.from_arrays(
        {"t": t, "qg": np.full(n, q), "qm": np.full(n, q), "f_ext": np.full(n, fext)},
        {"t": "s", "qg": "m", "qm": "m", "f_ext": "N"}, source="<hold>")


def test_constant_external_force_gives_the_static_position_error() -> None:
    model = emps.load_model()
    c = model.p.controller
    f = 50.0
    out = model.simulate(full_vector(model), _hold(4000, 0.1, f))
    # at rest: gtau*kp*kv*(qg - q) + f = 0
    assert out["qm"][-1] == pytest.approx(0.1 + f / (c.gtau * c.kp * c.kv), rel=1e-9, abs=1e-9)
    assert out["vir"][-1] == pytest.approx(-f / c.gtau, rel=1e-6)


def test_force_offset_at_rest_is_held_by_the_controller() -> None:
    model = emps.load_model()
    vec = full_vector(model, {"force_offset": -3.0})
    out = model.simulate(vec, _hold(4000, 0.05, 0.0))
    assert out["vir"][-1] == pytest.approx(-3.0 / model.p.controller.gtau, rel=1e-6)


def test_output_obeys_the_control_law() -> None:
    model = emps.load_model()
    t = np.arange(3000) * 1e-3
    qg = 0.05 * np.sin(2 * np.pi * 0.7 * t)
    rec = Recording.from_arrays({"t": t, "qg": qg, "qm": qg}, {"t": "s", "qg": "m", "qm": "m"},
                                source="<sine>")
    out = model.simulate(full_vector(model, {"coulomb_pos": 20.0, "coulomb_neg": 20.0}), rec)
    c = model.p.controller
    y = out["qm"]
    nu = c.kp * c.kv * (qg[2:] - y[2:]) - c.kv * (y[2:] - y[:-2]) / 2e-3
    np.testing.assert_allclose(out["vir"][2:], np.clip(nu, -c.u_max, c.u_max), atol=1e-9)


def test_controller_gains_in_the_recording_must_match_the_model() -> None:
    model = emps.load_model()
    rec = _hold(10, 0.0, 0.0)
    rec = Recording.from_arrays(dict(rec.channels), dict(rec.units), source="<g>",
                                constants={"kp": 100.0}, constant_units={"kp": "1/s"})
    with pytest.raises(RecordingError, match="constant 'kp': expected 160.18"):
        model.simulate(full_vector(model), rec)


def test_real_emps_forward_run_reproduces_position_and_voltage() -> None:
    if not EMPS.is_file():
        pytest.skip(f"EMPS data not found at {EMPS}")
    rec = from_emps_mat(EMPS)
    model = emps.load_model()
    published = full_vector(model, {"coulomb_pos": 20.39, "coulomb_neg": 20.39,
                                    "force_offset": -3.16})
    out = model.simulate(published, rec)
    rel = np.linalg.norm(out["vir"] - rec["vir"]) / np.linalg.norm(rec["vir"])
    assert rel < 0.06
    assert np.sqrt(np.mean((out["qm"] - rec["qm"]) ** 2)) < 3e-6
