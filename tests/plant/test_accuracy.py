"""The fixed-step plant against a tight-tolerance general integrator on the same equations."""

from __future__ import annotations

import numpy as np

from eha_ctrl import paramfile
from hil.plant import L, Plant
from hil.plant.params import load_rig
from hil.plant.reference import reference_run, reference_trace
from hil.plant.scenarios import bench_profile

RIG = load_rig()


def test_the_plant_tracks_radau_on_the_bench_scenario_within_its_budget() -> None:
    # The first 1.5 s of the bench scenario: a 100 mm/s extension under 30 kN with its
    # load reversal (valves opening onto loaded chambers, a check valve cracking). The
    # reference is scipy's Radau at rtol 1e-8 on the same right-hand side and device
    # firmware. Measured: at most 0.035 % (velocity; 0.01 % over the 20 s of
    # bench/plant.py); a Newton iteration stopped too early (a tolerance of 100 gives
    # 0.3 % on p_B) or a wrong stage formula shows up here far above the bound.
    cmds, ic = bench_profile(RIG, 20.0)
    cmds = cmds[:1500]
    trace = Plant(RIG, initial=ic).run(cmds)
    ys, algs = reference_run(RIG, ic, cmds, rtol=1e-8)
    for name, sim, ref in (
        ("p_pist", trace.alg[:, L.A_P_PIST], algs[:, L.A_P_PIST]),
        ("p_rod", trace.alg[:, L.A_P_ROD], algs[:, L.A_P_ROD]),
        ("p_A", trace.alg[:, L.A_P_A], algs[:, L.A_P_A]),
        ("p_B", trace.alg[:, L.A_P_B], algs[:, L.A_P_B]),
        ("position", trace.y[:, L.X], ys[:, L.X]),
        ("velocity", trace.y[:, L.V], ys[:, L.V]),
        ("motor_speed", trace.y[:, L.OMEGA], ys[:, L.OMEGA]),
    ):
        nrmse_pct = 100.0 * np.sqrt(np.mean((sim - ref) ** 2)) / np.ptp(ref)
        assert nrmse_pct < 0.1, f"{name}: NRMSE {nrmse_pct:.4f} % against Radau"


def test_the_reference_trace_records_sensors_and_auxiliary_state_of_the_same_run() -> None:
    # the acquired truth of the diagnosis (hil.rigmodel.model.Acquisition) is this trace
    quiet = paramfile.replace(RIG, {"sensors.pressure_noise": 0.0,
                                    "sensors.pressure_resolution": 0.0}, source="<test>")
    cmds, ic = bench_profile(quiet, 20.0)
    cmds = cmds[:60]
    tr = reference_trace(quiet, ic, cmds, rtol=1e-6)
    ys, algs = reference_run(quiet, ic, cmds, rtol=1e-6)
    assert np.array_equal(tr.y, ys) and np.array_equal(tr.alg, algs)
    assert np.allclose(tr.t, 1e-3 * np.arange(1, 61))
    assert np.allclose(tr.aux[:, L.TIME], tr.t, rtol=0, atol=1e-12)
    # noiseless, unquantised pressure sensors read the pressures at each period's end
    assert np.array_equal(tr.channel("p_pist"), tr.alg[:, L.A_P_PIST])
    assert np.array_equal(tr.channel("p_B"), tr.alg[:, L.A_P_B])
