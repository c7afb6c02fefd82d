"""The plant against analytic oracles and physical invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.signal import lfilter, lfiltic

from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import replace
from hil.plant import Command, InitialConditions, L, Plant
from hil.plant.params import load_rig
from hil.plant.scenarios import bench_profile
from hil.plant.state import stored_energy
from hil.rigmodel.model import sensor_filter

RIG = load_rig()


def hold(force: float, n: int, **kw: float) -> np.ndarray:
    """n periods of commands with the valves closed and the motor enabled at zero speed."""
    c = Command(enable=True, force=force, **kw).to_array()
    return np.tile(c, (n, 1))


def test_initial_state_is_static_equilibrium() -> None:
    plant = Plant(x0=0.2, force0=-30e3)
    tr = plant.run(hold(-30e3, 200))
    assert np.abs(tr.y[:, L.V]).max() < 1e-4
    assert abs(tr.x[-1] - 0.2) < 1e-4


def test_static_force_balance_and_closed_volume_build_up() -> None:
    """Valves closed, the rig pushes harder: the trapped piston chamber is compressed
    until p_pist*A_pist - p_rod*A_ann balances the load (friction vanishes at rest), and
    the rod has moved exactly as much as the trapped oil's bulk modulus allows."""
    rig = replace(RIG, {"lh_valve.leakage": 0.0, "diff_valve.leakage": 0.0})
    plant = Plant(rig, x0=0.2, force0=-10e3)
    oil = plant.y[L.OIL_PIST]
    plant.run(hold(-40e3, 1500))
    c = rig.cylinder
    pp, pr = plant.pressure("p_pist"), plant.pressure("p_rod")
    assert abs(plant.y[L.V]) < 1e-5
    f_cyl = pp * c.area_piston - pr * c.area_annulus
    assert f_cyl == pytest.approx(40e3, rel=2e-3)
    # closed volume: V = oil * exp(-(p - p_ref)/B)
    o = rig.oil
    v_expected = oil * math.exp(-(pp - o.reference_pressure) / o.bulk_modulus)
    x_expected = (v_expected - c.dead_volume) / c.area_piston
    assert plant.y[L.X] == pytest.approx(x_expected, abs=2e-6)
    assert plant.y[L.OIL_PIST] == pytest.approx(oil, rel=1e-12)


def test_displacement_flow_sets_the_velocity() -> None:
    """Q1 at constant pump speed: the pump displaces oil at inlet density, the chamber
    holds it compressed: v = (D*w - leakage) * exp(-(p_pist - p_B)/B) / A_pist."""
    cmds, ic = bench_profile(RIG, 1.2)
    tr = Plant(RIG, initial=ic).run(cmds)
    k = slice(900, 1100)  # steady extension at 100 mm/s under -30 kN
    w = tr.y[k, L.OMEGA].mean()
    dp = (tr.alg[k, L.A_P_A] - tr.alg[k, L.A_P_B]).mean()
    q = RIG.pump.displacement / (2 * math.pi) * w - RIG.pump.leakage * dp
    dpc = (tr.alg[k, L.A_P_PIST] - tr.alg[k, L.A_P_B]).mean()
    v = q * math.exp(-dpc / RIG.oil.bulk_modulus) / RIG.cylinder.area_piston
    assert tr.v[k].mean() == pytest.approx(v, rel=1e-3)


def test_speed_loop_settles_in_about_50_ms() -> None:
    n = 600
    cmds = np.tile(Command(enable=True, force=-10e3, i_lh_pist=1.3, i_lh_rod=1.3,
                           diff_rod=True).to_array(), (n, 1))
    cmds[200:, L.C_SPEED] = 2000 * 2 * math.pi / 60
    tr = Plant(RIG, x0=0.05, force0=-10e3).run(cmds)
    w = tr.y[200:, L.OMEGA]
    target = cmds[-1, L.C_SPEED]
    outside = np.nonzero(np.abs(w - target) > 0.02 * target)[0]
    settle_ms = (outside.max() + 1) * 1.0
    assert 30.0 <= settle_ms <= 80.0


def test_oil_is_conserved_and_energy_balances_over_the_bench_cycle() -> None:
    cmds, ic = bench_profile(RIG, 7.0)
    plant = Plant(RIG, initial=ic)
    oil0 = plant.total_oil()
    e0 = plant.stored_energy()
    plant.run(cmds)
    assert plant.total_oil() == pytest.approx(oil0, rel=1e-12)
    e = plant.energies()
    inputs = e["shaft"] + e["supply"]
    losses = sum(plant.energy[i] for i in L.LOSS_SLOTS)
    stored = plant.stored_energy() - e0
    through = sum(abs(plant.energy[i]) for i in L.LOSS_SLOTS) + abs(e["shaft"]) + abs(e["supply"])
    assert abs(inputs - losses - stored) <= 0.01 * through
    assert all(plant.energy[i] >= -1e-6 for i in L.LOSS_SLOTS)  # losses are dissipative
    # electric input = shaft + motor/inverter losses
    assert e["electric"] == pytest.approx(e["shaft"] + e["motor_loss"], rel=1e-9)


def test_accumulator_follows_the_adiabatic_law_over_a_stroke() -> None:
    cmds, ic = bench_profile(RIG, 3.0)
    plant = Plant(RIG, initial=ic)
    x0 = plant.y[L.X]
    tr = plant.run(cmds)
    acc = RIG.accumulator
    p0 = acc.precharge * RIG.oil.temperature / acc.precharge_temperature
    vg0 = acc.gas_volume * (p0 / ic.p_acc0) ** (1 / acc.polytropic)
    dv = (RIG.cylinder.area_piston - RIG.cylinder.area_annulus) * (tr.x[-1] - x0)
    p_expected = ic.p_acc0 * (vg0 / (vg0 + dv)) ** acc.polytropic
    # chamber compression at the new load moves a little oil too: within 1 %
    assert tr.alg[-1, L.A_P_LP] == pytest.approx(p_expected, rel=0.01)
    assert tr.alg[-1, L.A_P_LP] < ic.p_acc0  # extending drains the accumulator


def test_replay_mode_reproduces_the_rig() -> None:
    """Feeding the measured speed, currents, valve states and load-cell force back in
    (replay mode) predicts the pressures and position the rig produced."""
    cmds, ic = bench_profile(RIG, 4.0)
    tr = Plant(RIG, initial=ic, seed=3).run(cmds)
    m = tr.meas
    r = np.zeros_like(cmds)
    r[:, L.C_SPEED] = m[:, L.M_SPEED]
    r[:, L.C_I_LHP] = m[:, L.M_I_LHP]
    r[:, L.C_I_LHR] = m[:, L.M_I_LHR]
    r[:, L.C_DIFF_PIST] = m[:, L.M_DIFF_PIST]
    r[:, L.C_DIFF_ROD] = m[:, L.M_DIFF_ROD]
    r[:, L.C_FORCE] = m[:, L.M_F_LC]
    rp = Plant(RIG, initial=ic, mode="replay").run(r)
    for i in (L.M_P_PIST, L.M_P_ROD, L.M_X):
        a, b = m[:, i], rp.meas[:, i]
        assert np.sqrt(np.mean((a - b) ** 2)) / (a.max() - a.min()) < 0.02


def test_a_replayed_coil_current_acts_when_it_was_measured() -> None:
    """A measured current is the coil's at the end of its period: the replay interpolates
    it within the period, so the replayed spool follows the rig's. Held over the period,
    each sample acted half a period early: the opening was up to 0.020 off (0.0017 now)."""
    n = 600
    cmds = np.zeros((n, L.NC))
    for c in (L.C_ENABLE, L.C_VALID, L.C_VALID_VALVES):
        cmds[:, c] = 1.0
    cmds[:, L.C_TORQUE_LIMIT] = RIG.inverter.peak_torque
    cmds[100:300, L.C_I_LHP] = 1.0  # LH_pist opens for 0.2 s; the coil takes ms to follow
    cmds[:, L.C_FORCE] = -5000.0
    tr = Plant(RIG, x0=0.1, force0=-5000.0, seed=1).run(cmds)
    r = np.zeros_like(cmds)
    for c, i in ((L.C_SPEED, L.M_SPEED), (L.C_I_LHP, L.M_I_LHP), (L.C_I_LHR, L.M_I_LHR),
                 (L.C_DIFF_PIST, L.M_DIFF_PIST), (L.C_DIFF_ROD, L.M_DIFF_ROD),
                 (L.C_FORCE, L.M_F_LC)):
        r[:, c] = tr.meas[:, i]
    assert 0.3 < r[101, L.C_I_LHP] < 0.8  # the samples catch the coil mid-rise
    rp = Plant(RIG, x0=0.1, force0=-5000.0, mode="replay").run(r)
    truth, replay = tr.aux[:, L.S_LHP], rp.aux[:, L.S_LHP]
    assert truth.max() > 0.5
    assert np.abs(truth - replay).max() < 0.005


def test_drives_mode_reproduces_the_rig_from_commands_and_measured_force() -> None:
    """Drives mode: the commands drive the simulated drives as in rig mode, the measured
    load-cell force replaces the load rig; pressures, position and speed follow the rig,
    and a drive effect (a speed-request lag) acts in this mode as it does on the rig."""
    cmds, ic = bench_profile(RIG, 4.0)
    lag = replace(RIG, {"inverter.speed_lag": 0.03})
    for rig in (RIG, lag):
        tr = Plant(rig, initial=ic, seed=3).run(cmds)
        r = cmds.copy()
        r[:, L.C_FORCE] = tr.meas[:, L.M_F_LC]
        dr = Plant(rig, initial=ic, mode="drives").run(r)
        for i in (L.M_P_PIST, L.M_P_ROD, L.M_X, L.M_SPEED):
            a, b = tr.meas[:, i], dr.meas[:, i]
            assert np.sqrt(np.mean((a - b) ** 2)) / (a.max() - a.min()) < 0.02, (rig, i)
    # the lag shows in drives mode: without it the speed misses the lagged rig's
    truth = Plant(lag, initial=ic, seed=3).run(cmds)
    r = cmds.copy()
    r[:, L.C_FORCE] = truth.meas[:, L.M_F_LC]
    err = [np.sqrt(np.mean((Plant(rig, initial=ic, mode="drives").run(r).y[:, L.OMEGA]
                            - truth.y[:, L.OMEGA]) ** 2)) for rig in (RIG, lag)]
    assert err[0] > 5.0 * err[1]


def test_drives_time_out_and_hold_the_load() -> None:
    """No valid command for longer than the drives' timeout: motor stops, valves close."""
    cmds, ic = bench_profile(RIG, 1.0)
    plant = Plant(RIG, initial=ic)
    plant.run(cmds)
    assert plant.y[L.V] > 0.05
    stale = cmds[-1].copy()
    stale[L.C_VALID] = 0.0
    stale[L.C_VALID_VALVES] = 0.0
    tr = plant.run(np.tile(stale, (1000, 1)))
    assert tr.meas[-1, L.M_INV_STATE] == 2.0
    assert abs(tr.y[-1, L.OMEGA]) < 5.0
    assert tr.aux[-1, L.S_LHP] == 0.0 and tr.aux[-1, L.S_LHR] == 0.0
    x_hold = tr.x[-500]
    assert abs(tr.x[-1] - x_hold) < 1e-4  # holds the 30 kN load


def test_bad_initial_conditions_and_arguments() -> None:
    with pytest.raises(ParamError, match=r"x0 \[m\]: expected 0 <= value <= 0.35"):
        Plant(x0=0.5)
    with pytest.raises(ParamError, match="mode"):
        Plant(mode="fast")
    with pytest.raises(TypeError, match="unexpected keyword"):
        Plant(x_0=0.1)
    with pytest.raises(ValueError, match=r"expected shape \(n, 11\)"):
        Plant().run(np.zeros((3, 4)))


def test_sensors_quantise_and_add_noise() -> None:
    plant = Plant(x0=0.1, force0=0.0, seed=1)
    tr = plant.run(hold(0.0, 300))
    p = tr.meas[:, L.M_P_ACC]
    res = RIG.sensors.pressure_resolution
    assert np.allclose(p / res, np.round(p / res))
    assert 0.3 * RIG.sensors.pressure_noise < p.std() < 3 * RIG.sensors.pressure_noise
    again = Plant(x0=0.1, force0=0.0, seed=1).run(hold(0.0, 300))
    assert np.array_equal(again.meas, tr.meas)  # deterministic per seed


segment = st.tuples(
    st.floats(-700.0, 700.0),  # speed request [rad/s]
    st.floats(0.0, 1.5),
    st.floats(0.0, 1.5),  # LH currents [A]
    st.booleans(),
    st.booleans(),  # Diff valves
    st.floats(-45e3, 45e3),  # rig force [N]
)


@given(st.lists(segment, min_size=2, max_size=5), st.floats(0.02, 0.33))
def test_invariants_under_random_commands(segs: list, x0: float) -> None:
    """Any command sequence: states finite, pressures above vapour pressure,
    position within the stroke (plus the end stops' contact compliance), oil conserved."""
    rows = []
    for w, ip, ir, dp, dr, f in segs:
        c = Command(speed=w, enable=True, i_lh_pist=ip, i_lh_rod=ir, diff_pist=dp, diff_rod=dr,
                    force=f).to_array()
        rows.append(np.tile(c, (120, 1)))
    cmds = np.vstack(rows)
    plant = Plant(RIG, initial=InitialConditions(x0=x0, force0=segs[0][5]))
    oil0 = plant.total_oil()
    tr = plant.run(cmds)
    assert np.isfinite(tr.y).all() and np.isfinite(tr.alg).all()
    assert tr.alg[:, : L.A_P_L2 + 1].min() >= RIG.oil.vapour_pressure
    margin = 5e-3
    assert -margin <= tr.x.min() and tr.x.max() <= RIG.cylinder.stroke + margin
    assert plant.total_oil() == pytest.approx(oil0, rel=1e-11)
    assert stored_energy(plant.y, plant.params) >= 0.0


def test_valve_dead_time_delays_the_opening() -> None:
    rig = replace(RIG, {"lh_valve.dead_time": 0.02})
    cmds = np.tile(Command(enable=True, force=-10e3).to_array(), (200, 1))
    cmds[50:, L.C_I_LHP] = 1.3
    a = Plant(RIG, x0=0.1, force0=-10e3).run(cmds).aux[:, L.S_LHP]
    b = Plant(rig, x0=0.1, force0=-10e3).run(cmds).aux[:, L.S_LHP]
    first = lambda s: int(np.argmax(s > 0.05))  # noqa: E731
    assert first(b) - first(a) == 20  # periods of 1 ms


def test_hose_pipe_loss_adds_the_pressure_drop() -> None:
    """With a pipe loss c2*q^2 in the hose, p_A - p_pist grows by c2*q^2 at steady flow."""
    cmds, ic = bench_profile(RIG, 1.2)
    c2 = 2e12  # 0.8 bar at 0.2 L/s... scaled below
    rig = replace(RIG, {"cylinder.hose_c2": c2})
    k = slice(900, 1100)
    base = Plant(RIG, initial=ic).run(cmds)
    with_pipe = Plant(rig, initial=ic).run(cmds)
    q = RIG.cylinder.area_piston * with_pipe.v[k].mean()
    d0 = (base.alg[k, L.A_P_A] - base.alg[k, L.A_P_PIST]).mean()
    d1 = (with_pipe.alg[k, L.A_P_A] - with_pipe.alg[k, L.A_P_PIST]).mean()
    assert d1 - d0 == pytest.approx(c2 * q * q, rel=0.05)


def test_rig_compliance_deflects_the_sensed_position_by_the_load() -> None:
    """The position is sensed on the crossbeam: a coupling compliance c adds c*F_lc to
    the reading; the rod itself (and the hydraulics) do not move; c = 0 is rigid."""
    quiet = {"sensors.position_noise": 0.0, "sensors.position_resolution": 0.0}
    rigid = replace(RIG, quiet)
    soft = replace(RIG, {**quiet, "rig.compliance": 2e-8})
    a = Plant(rigid, x0=0.2, force0=-20e3).run(hold(-20e3, 300))
    b = Plant(soft, x0=0.2, force0=-20e3).run(hold(-20e3, 300))
    assert np.array_equal(a.y, b.y)
    dx = b.channel("x") - a.channel("x")
    assert dx == pytest.approx(2e-8 * b.alg[:, L.A_F_LC], rel=1e-9, abs=1e-12)
    assert dx.mean() == pytest.approx(-4e-4, rel=1e-3)


def test_force_offset_shifts_the_static_balance() -> None:
    rig = replace(RIG, {"cylinder.force_offset": 2000.0, "lh_valve.leakage": 0.0})
    plant = Plant(rig, x0=0.2, force0=-20e3)
    plant.run(hold(-20e3, 1500))
    c = rig.cylinder
    f_cyl = plant.pressure("p_pist") * c.area_piston - plant.pressure("p_rod") * c.area_annulus
    assert f_cyl == pytest.approx(20e3 + 2000.0, rel=2e-3)


def test_injected_device_faults() -> None:
    cmds, ic = bench_profile(RIG, 1.0)
    plant = Plant(RIG, initial=ic)
    plant.run(cmds[:800])
    c = cmds[800].copy()
    c[L.C_FAULT] = L.FAULT_INVERTER | L.FAULT_LHP_OPEN
    tr = plant.run(np.tile(c, (150, 1)))
    assert tr.meas[-1, L.M_INV_STATE] == 3.0
    assert tr.meas[-1, L.M_VALVE_FAULT] == L.FAULT_LHP_OPEN
    assert tr.aux[-1, L.S_LHP] == 0.0  # the open-circuit valve closed
    assert tr.aux[-1, L.T_MOTOR] == pytest.approx(0.0, abs=1e-6)  # tripped drive: no torque
    leak = Plant(RIG, x0=0.1, force0=0.0)
    f = Command(enable=True, fault=L.FAULT_LP_LEAK).to_array()
    tr = leak.run(np.tile(f, (4000, 1)))
    assert tr.alg[-1, L.A_P_LP] < RIG.accumulator.min_pressure  # drained below 1.2 bar


def test_a_transmitter_of_finite_bandwidth_lags_a_ramp_by_its_time_constant() -> None:
    """The first-order low-pass on samples (first-order hold) is exact for a ramp: from
    rest at t = 0 its output is t - tau (1 - exp(-t/tau))."""
    bw, h = 1500.0, 2.5e-4
    tau = 1.0 / (2.0 * math.pi * bw)
    num, den = sensor_filter(bw, h)
    t = h * np.arange(40)
    got = lfilter(num, den, t)
    assert np.allclose(got, t - tau * (1.0 - np.exp(-t / tau)), rtol=0.0, atol=1e-15)


def test_the_plant_s_pressure_transmitters_low_pass_the_true_pressures() -> None:
    """With ``sensors.pressure_bandwidth`` the measured pressures are the ideal ones
    through that filter (scipy's first-order-hold discretisation, at rest at the first
    sample); the states and every other channel stay as they were."""
    quiet = replace(RIG, {"sensors.pressure_noise": 0.0, "sensors.pressure_resolution": 0.0})
    cmds, ic = bench_profile(quiet, duration=1.0)
    ideal = Plant(quiet, initial=ic).run(cmds)
    lagged = Plant(replace(quiet, {"sensors.pressure_bandwidth": 1500.0}), initial=ic).run(cmds)
    assert np.array_equal(lagged.y, ideal.y)
    num, den = sensor_filter(1500.0, ideal.period)
    pressures = [L.M_P_PIST, L.M_P_ROD, L.M_P_A, L.M_P_B, L.M_P_ACC]
    for ch in pressures:
        u = ideal.meas[:, ch]
        want, _ = lfilter(num, den, u, zi=lfiltic(num, den, [u[0]], [u[0]]))
        assert np.allclose(lagged.meas[:, ch], want, rtol=1e-12, atol=1e-6)
        # the lag shows: about tau/period (0.11) of the largest step between samples
        assert np.abs(lagged.meas[:, ch] - u).max() > 0.05 * np.abs(np.diff(u)).max()
    others = [c for c in range(L.NM) if c not in pressures]
    assert np.array_equal(lagged.meas[:, others], ideal.meas[:, others])
