"""Energy bookkeeping: paper 002 Table 4.1, sign splitting, the plant's loss breakdown."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.cycles.energy import (
    CycleEnergies,
    boundary_energy,
    cycle_energies,
    dissipation_ratio,
    eha_stored_energy,
    eta1,
    eta2,
    loss_breakdown,
    quasi_stationary_efficiency,
    trace_energies,
)
from hil.plant import Plant
from hil.plant.params import load_rig
from hil.plant.scenarios import bench_profile

RIG = load_rig()

# Paper 002, Table 4.1 [kJ]; columns: dig and dump, air grading, excavating x boom, arm, bucket
COLS = ("DD boom", "DD arm", "DD bucket", "AG boom", "AG arm", "AG bucket",
        "EX boom", "EX arm", "EX bucket")
CYL_OUT = (-144.3, -24.9, -50.5, -55.0, -0.7, -0.04, -69.2, -41.1, -34.3)
CYL_IN = (113.8, 21.5, 9.5, 48.6, 7.6, 0.26, 65.1, 4.5, 10.0)
ELEC_IN = (237.2, 122.5, 168.0, 88.9, 51.2, 0.66, 127.0, 129.5, 115.0)
ELEC_OUT = (-53.9, -21.3, -7.7, -30.2, -7.9, -0.08, -39.3, -10.1, -6.3)
ACC_SUM = (-0.88, -2.04, -0.75, -0.06, -0.88, -0.05, -0.50, -0.38, -0.66)
LOSS = (151.8, 95.7, 118.5, 52.3, 49.3, 0.75, 83.2, 82.3, 83.8)
ETA1 = (79.1, 25.1, 31.6, 93.7, 1.6, 8.1, 79.3, 34.5, 31.7)
ETA2 = (57.1, 33.9, 34.2, 62.3, 16.6, 19.3, 57.1, 39.3, 33.9)
DR = (0.59, 2.06, 1.98, 0.50, 5.98, 2.48, 0.62, 1.81, 1.89)


def _half_ulp(x: float) -> float:
    """Half a unit of the last printed digit of a table entry [kJ]."""
    s = f"{abs(x)}"
    decimals = len(s.split(".")[1]) if "." in s else 0
    return 0.5 * 10.0**-decimals


def _table(k: int, acc_in: float = 0.0) -> CycleEnergies:
    return CycleEnergies(cyl_in=CYL_IN[k] * 1e3, cyl_out=CYL_OUT[k] * 1e3,
                         elec_in=ELEC_IN[k] * 1e3, elec_out=ELEC_OUT[k] * 1e3,
                         acc_in=acc_in * 1e3, acc_out=(ACC_SUM[k] - acc_in) * 1e3,
                         loss=LOSS[k] * 1e3)


def _bounds(f, k: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Range of f over the rounding box of the table entries (corners)."""
    vals = []
    entries = [CYL_IN, CYL_OUT, ELEC_IN, ELEC_OUT, ACC_SUM, LOSS]
    for corner in range(2**6):
        x = [e[k] + (_half_ulp(e[k]) if corner >> j & 1 else -_half_ulp(e[k]))
             for j, e in enumerate(entries)]
        ce = CycleEnergies(cyl_in=x[0], cyl_out=min(x[1], 0.0), elec_in=x[2],
                           elec_out=min(x[3], 0.0), acc_in=0.0, acc_out=min(x[4], 0.0),
                           loss=x[5])
        vals.append(f(ce))
    return min(vals), max(vals)


@pytest.mark.parametrize("k", range(9), ids=COLS)
def test_eta1_and_dr_reproduce_table_4_1_within_rounding(k: int) -> None:
    e = _table(k)
    # exact to the printed digit, or within the rounding box of the inputs
    lo, hi = _bounds(eta1, k)
    assert lo - 0.0005 <= ETA1[k] / 100 <= hi + 0.0005
    lo, hi = _bounds(dissipation_ratio, k)
    assert lo - 0.005 <= DR[k] <= hi + 0.005
    if k not in (4, 5):  # air-grading arm and bucket: too few printed digits to be exact
        assert round(eta1(e) * 100, 1) == pytest.approx(ETA1[k], abs=0.1 + 1e-9)
        assert round(dissipation_ratio(e), 2) == pytest.approx(DR[k], abs=0.01 + 1e-9)


@pytest.mark.parametrize("k", range(9), ids=COLS)
def test_table_loss_is_the_net_of_the_boundaries(k: int) -> None:
    e = _table(k)
    assert e.boundary_sum / 1e3 == pytest.approx(LOSS[k], abs=0.15)


@pytest.mark.parametrize("k", range(9), ids=COLS)
def test_eta2_of_table_4_1_needs_an_accumulator_input_the_table_does_not_list(k: int) -> None:
    """With E_acc,in = 0 eta2 comes out 0.3-1.0 points below the table in every column:
    the paper's eta2 includes a gross accumulator input that only appears netted in
    sum E_acc. The input that reproduces the table is small and positive."""
    assert eta2(_table(k)) * 100 < ETA2[k] - 0.2
    needed = LOSS[k] / (1.0 - ETA2[k] / 100) - ELEC_IN[k] - CYL_IN[k]  # [kJ]
    assert 0.0 < needed < 3.0
    assert eta2(_table(k, acc_in=needed)) * 100 == pytest.approx(ETA2[k], abs=1e-9)


def test_boundary_energy_splits_by_sign_per_sample() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    p = 100.0 * np.sin(2 * np.pi * t)
    be = boundary_energy(t, p)
    assert be.inp == pytest.approx(100.0 / np.pi, rel=1e-3)
    assert be.out == pytest.approx(-100.0 / np.pi, rel=1e-3)
    assert abs(be.net) < 1e-9 * be.inp + 1e-9


def test_cycle_energies_signs_and_loss() -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    v = np.where(t < 1.0, 0.1, -0.1)
    force = np.where(t < 1.0, -10e3, -10e3)  # pushing load: EHA lifts, then lowers it
    u = np.full_like(t, 48.0)
    i = np.where(t < 1.0, 30.0, -5.0)
    ce = cycle_energies(t, force, v, u, i, np.full_like(t, 5e5), np.zeros_like(t),
                        stored_change=0.0)
    assert ce.cyl_out == pytest.approx(-1000.0, rel=1e-2)
    assert ce.cyl_in == pytest.approx(1000.0, rel=1e-2)
    assert ce.elec_in == pytest.approx(1440.0, rel=1e-2)
    assert ce.elec_out == pytest.approx(-240.0, rel=1e-2)
    assert ce.loss == pytest.approx(1200.0, rel=1e-2)
    assert dissipation_ratio(ce) == pytest.approx(0.6, rel=1e-2)


def test_loss_breakdown_detects_a_missing_loss() -> None:
    """Drop one component's loss: the EHA balance no longer closes (the check can fail)."""
    cmds, ic = bench_profile(RIG, 3.0)
    plant = Plant(RIG, initial=ic)
    e0, s0 = plant.stored_energy(), eha_stored_energy(plant.y, plant.params)
    plant.run(cmds)
    en = plant.energies()
    en["pump_leakage"] = 0.0
    lb = loss_breakdown(en, stored_change=plant.stored_energy() - e0,
                        eha_stored_change=eha_stored_energy(plant.y, plant.params) - s0)
    assert lb.eha_closure > 0.02


def test_negative_inputs_are_rejected_with_the_field_named() -> None:
    with pytest.raises(ValueError, match="cyl_in"):
        CycleEnergies(cyl_in=-1.0, cyl_out=0.0, elec_in=0.0, elec_out=0.0, acc_in=0.0,
                      acc_out=0.0, loss=0.0)


def test_quasi_stationary_efficiency_counts_nets_by_sign() -> None:
    assert quasi_stationary_efficiency({"mech": 800.0, "elec": -600.0, "acc": -40.0}) == \
        pytest.approx(0.8)
    assert math.isnan(quasi_stationary_efficiency({"mech": 0.0, "elec": -1.0}))


def test_loss_breakdown_closes_the_plant_balance_on_an_open_loop_run() -> None:
    cmds, ic = bench_profile(RIG, 7.0)
    plant = Plant(RIG, initial=ic)
    e0, s0 = plant.stored_energy(), eha_stored_energy(plant.y, plant.params)
    tr = plant.run(cmds)
    s1 = eha_stored_energy(plant.y, plant.params)
    lb = loss_breakdown(plant.energies(), stored_change=plant.stored_energy() - e0,
                        eha_stored_change=s1 - s0)
    assert lb.closure <= 0.01
    assert lb.eha_closure <= 0.01  # the EHA alone, not hidden by the rig's large losses
    assert all(v >= -1e-6 for v in lb.groups.values())
    assert lb.groups["inverter + motor"] > 0 and lb.groups["LH valves incl. throttling"] > 0
    # the EHA's boundary view agrees with its components: loss from the boundary
    # energies (true accumulator flow) = EHA component losses + what the EHA stored
    ce = trace_energies(tr, RIG, accumulator_flow="true", stored_change=s1 - s0)
    en = plant.energies()
    assert ce.elec_in + ce.elec_out == pytest.approx(en["electric"], rel=1e-2)
    assert ce.cyl_in + ce.cyl_out == pytest.approx(en["load"], rel=1e-2, abs=5.0)
    assert ce.loss == pytest.approx(lb.eha_loss, rel=0.01)
