"""Metrics on hand-made traces: sequence, extra switches, deviation, settling, rest."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_model import slots as L
from hil.harness.closed_loop import STATUS_NAMES, Result
from hil.suite.cases import load_suite
from hil.suite.metrics import evaluate, sequence_of
from hil.suite.report import COLUMNS, markdown


def test_sequence_collapses_repeats_and_standstill() -> None:
    live = np.array([0, 0, 1, 1, 1, 0, 1, 4, 4, 0])
    assert sequence_of(live) == ["Q1", "Q4"]


def _result(case, v_fn, live_fn) -> Result:
    dt = 1e-3
    n = int(round(case.duration / dt))
    t = dt * np.arange(1, n + 1)
    v_case = np.array([case.velocity(k * dt) for k in range(n)])
    v = np.array([v_fn(tk, vc) for tk, vc in zip(t, v_case, strict=True)])
    alg = np.full((n, L.NALG), 3e5)
    status = np.zeros((n, len(STATUS_NAMES)))
    status[:, STATUS_NAMES.index("live")] = [live_fn(tk) for tk in t]
    status[:, STATUS_NAMES.index("v_req")] = v_case
    energy = {k: 0.0 for k in L.POWER_NAMES}
    return Result(t, v_case, np.zeros(n), v, np.zeros(n), alg, np.zeros((n, L.NM)),
                  np.zeros((n, L.NC)), status, energy)


def test_perfect_tracking_passes_with_a_rest() -> None:
    c = load_suite().case("vr_F-30kN_v+100")
    t0, t1 = c.window
    mid = 0.5 * (t0 + t1)

    def v(t: float, vc: float) -> float:
        return 0.0 if abs(t - mid) < 0.04 else vc

    res = _result(c, v, lambda t: 1 if t < mid else 4)
    m = evaluate(c, res)
    assert m["passed"], m["fail_reasons"]
    assert m["sequence"] == ["Q1", "Q4"] and m["extra_switches"] == 0
    assert m["rest_s"] >= 0.07
    assert m["settling_time_s"] == 0.0


def test_extra_switch_and_late_deviation_fail() -> None:
    c = load_suite().case("vr_F-30kN_v+100")
    t0, t1 = c.window
    mid = 0.5 * (t0 + t1)

    def live(t: float) -> int:
        return 1 if t < mid else (4 if t < mid + 0.2 else (1 if t < mid + 0.25 else 4))

    res = _result(c, lambda t, vc: vc + (0.01 if t > t1 + 0.4 else 0.0), live)
    m = evaluate(c, res)
    assert m["sequence"] == ["Q1", "Q4", "Q1", "Q4"] and m["extra_switches"] == 2
    assert not m["passed"]
    assert set(m["fail_reasons"]) >= {"sequence", "settled", "rest_visible"}
    assert m["late_velocity_deviation_mm_s"] == pytest.approx(10.0)


def test_energies_keep_the_load_rig_apart_from_the_eha() -> None:
    c = load_suite().case("vr_F-30kN_v+100")
    res = _result(c, lambda t, vc: vc, lambda t: 1)
    res.energy.update(electric=1000.0, pump_leakage=300.0, motor_loss=200.0,
                      servovalve=17000.0, rig_friction=50.0, supply=17300.0)
    m = evaluate(c, res)
    assert m["energy_electric_J"] == 1000.0
    assert m["energy_loss_J"] == 500.0  # the EHA's own: pump and inverter + motor
    assert m["energy_rig_loss_J"] == 17050.0 and m["energy_rig_supply_J"] == 17300.0
    # over a bus the rig's supply and losses are not measured
    res.energy.update(supply=float("nan"), servovalve=float("nan"), rig_friction=float("nan"))
    m = evaluate(c, res)
    assert m["energy_rig_supply_J"] is None and m["energy_rig_loss_J"] is None
    assert m["energy_loss_J"] == 500.0
    row = markdown([m], "t").splitlines()[-1]
    assert "| 500 | - |" in row  # EHA E_loss, then rig E_supply


def test_report_energy_headings() -> None:
    heads = dict(COLUMNS)
    assert heads["energy_loss_J"] == "EHA E_loss [J]"
    assert heads["energy_rig_supply_J"] == "rig E_supply [J]"


def test_a_request_beyond_the_drive_is_judged_against_the_rig_s_feasible_velocity() -> None:
    """The feasible velocity comes from the rig's parameters and pressures alone: a hand-made
    run at 150 mm/s that the pump pressure of 200 bar makes impossible is beyond the drive,
    and delivering less than the velocity at FEASIBLE_POWER_SHARE of the power fails; the
    same run at a pressure the drive can power is not judged on it."""

    c = load_suite().case("vr_F+45kN_v+150")

    def live(t: float) -> int:
        return 2 if c.velocity(t) > 0 else (3 if c.velocity(t) < 0 else 0)

    def run(dp: float, share: float) -> dict:
        res = _result(c, lambda t, vc: share * vc, live)
        res.alg[:, L.A_P_A] = 1e5 + max(dp, 0.0)
        res.alg[:, L.A_P_B] = 1e5 + max(-dp, 0.0)
        return evaluate(c, res)

    m = run(200e5, 0.5)
    assert m["beyond_drive"] and m["feasible_velocity_mm_s"] < 150.0
    assert not m["checks"]["feasible_velocity"]
    assert m["feasible_delivered_pct"] < 90.0
    assert run(200e5, 0.99)["checks"]["feasible_velocity"]
    assert "feasible_velocity" not in run(2e5, 1.0)["checks"]
