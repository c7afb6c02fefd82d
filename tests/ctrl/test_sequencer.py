"""Valve/motor synchroniser: valve table, every switch's chain of phases, interlocks."""

from __future__ import annotations

import pytest

from eha_ctrl import sequencer as sq
from eha_ctrl.sequencer import TABLE, SyncInputs, SyncState
from eha_ctrl.types import Motor, Phase, Sensors, Valve
from eha_ctrl.types import Quadrant as Q
from tests.ctrl.helpers import BAR, P, sensors

DT = 1e-3
C, O, M = Valve.CLOSED, Valve.OPEN, Valve.METER


def live(q: Q) -> SyncState:
    row = TABLE[q]
    return SyncState(Phase.LIVE, q, q, sq.Kind.REST, 1.0, row.lh_pist, row.lh_rod,
                     row.diff_pist, row.diff_rod)


def run(state: SyncState, requested: Q, v: float, sens: Sensors, n: int,
        prepress_follows: bool = True):
    """Step n periods; the Diff feedback follows the commands one period late and, if
    asked, a port under PREPRESS reaches its chamber pressure one period later."""
    trace = []
    for k in range(n):
        state, out, ev = sq.step(state, SyncInputs(requested, v, sens, False, k * DT), P, DT)
        trace.append((state, out, ev))
        sens = sens._replace(diff_pist_fb=out.diff_pist, diff_rod_fb=out.diff_rod)
        if prepress_follows and out.motor == Motor.PREPRESS:
            sens = sens._replace(p_a=sens.p_pist) if out.prepress_port_a else \
                sens._replace(p_b=sens.p_rod)
    return state, trace


def phases(trace) -> list[Phase]:
    seq: list[Phase] = []
    for _, out, _ in trace:
        if not seq or seq[-1] != out.phase:
            seq.append(out.phase)
    return seq


def test_valve_table() -> None:
    assert TABLE[Q.Q1] == sq.ValveSet(C, M, False, True)
    assert TABLE[Q.Q2] == sq.ValveSet(O, O, True, False)
    assert TABLE[Q.Q3] == sq.ValveSet(M, C, True, False)
    assert TABLE[Q.Q4] == sq.ValveSet(O, O, False, True)
    for row in TABLE.values():
        assert not (row.diff_pist and row.diff_rod)


def _fb(q: Q, **kw: float) -> Sensors:
    row = TABLE[q]
    return sensors(diff_pist_fb=row.diff_pist, diff_rod_fb=row.diff_rod, **kw)


# loaded chamber pressures for each reversal of the velocity reversal test case
PIST_LOADED = dict(p_pist=100 * BAR, p_a=5 * BAR)   # pushing load, pump stopped
ROD_LOADED = dict(p_rod=100 * BAR, p_b=5 * BAR)     # pulling load


@pytest.mark.parametrize(
    ("a", "b", "v", "press", "chain", "rest"),
    [
        (Q.Q1, Q.Q4, -0.01, PIST_LOADED, [Phase.PREPRESS, Phase.OPENING, Phase.LIVE], True),
        (Q.Q3, Q.Q2, 0.01, ROD_LOADED, [Phase.PREPRESS, Phase.OPENING, Phase.LIVE], True),
        (Q.Q3, Q.Q1, 0.01, {}, [Phase.BREAK, Phase.OPENING, Phase.MAKE, Phase.LIVE], True),
        (Q.Q1, Q.Q3, -0.01, {}, [Phase.BREAK, Phase.MAKE, Phase.LIVE], False),
        (Q.Q2, Q.Q3, -0.01, ROD_LOADED, [Phase.LIVE], False),
        (Q.Q4, Q.Q1, 0.01, PIST_LOADED, [Phase.LIVE], False),
        (Q.Q1, Q.Q2, 0.1, {}, [Phase.BREAK, Phase.MAKE, Phase.OPENING, Phase.LIVE], False),
        (Q.Q3, Q.Q4, -0.1, {}, [Phase.BREAK, Phase.MAKE, Phase.OPENING, Phase.LIVE], False),
        (Q.Q2, Q.Q1, 0.1, {}, [Phase.PRESET, Phase.BREAK, Phase.MAKE, Phase.LIVE], False),
        (Q.Q4, Q.Q3, -0.1, {}, [Phase.PRESET, Phase.BREAK, Phase.MAKE, Phase.LIVE], False),
    ],
)
def test_each_switch_runs_its_chain(a: Q, b: Q, v: float, press: dict, chain: list,
                                    rest: bool) -> None:
    st, trace = run(live(a), b, v, _fb(a, **press), 300)
    seen = phases(trace)
    assert seen == chain
    assert st.live == b and st.phase == Phase.LIVE
    transient = [out for _, out, _ in trace if out.phase != Phase.LIVE]
    if rest:  # motor at standstill during the whole chain
        assert all(out.motor in (Motor.ZERO, Motor.PREPRESS) for out in transient)
        assert all(out.v_motor == 0.0 for out in transient)
        assert sum(1 for _ in transient) * DT >= P.sync.rest_time - DT
    else:
        assert all(out.motor == Motor.FOLLOW for out in transient)
    # the switch is reported live once
    lives = [e for _, _, ev in trace for e in ev if e.kind == "quadrant_live"]
    assert len(lives) == 1 and lives[0].detail == f"{a.name} -> {b.name} live"
    # the new valve table is in force at the end
    row = TABLE[b]
    last = trace[-1][1]
    assert (last.diff_pist, last.diff_rod) == (row.diff_pist, row.diff_rod)


def test_start_from_standstill_pre_pressurises_a_loaded_outflow_chamber() -> None:
    sens = sensors(**PIST_LOADED)
    st, trace = run(SyncState(), Q.Q4, -0.01, sens, 200)
    assert phases(trace)[:3] == [Phase.PREPRESS, Phase.OPENING, Phase.MAKE]
    assert st.live == Q.Q4
    first_open = next(i for i, (_, out, _) in enumerate(trace) if out.lhp != C)
    assert trace[first_open - 1][1].motor == Motor.PREPRESS


def test_peak_current_window_on_opening() -> None:
    st, trace = run(live(Q.Q1), Q.Q4, -0.01, _fb(Q.Q1, **PIST_LOADED), 200)
    peaks = [out.peak_pist for _, out, _ in trace if out.lhp == O]
    n_peak = sum(peaks)
    assert peaks[0] and n_peak == pytest.approx(P.sync.peak_time / DT, abs=1)


def test_prepress_timeout_falls_back_to_hold() -> None:
    st, trace = run(live(Q.Q1), Q.Q4, -0.01, _fb(Q.Q1, **PIST_LOADED), 600,
                    prepress_follows=False)
    assert st.phase == Phase.HOLD
    faults = [out.fault for _, out, _ in trace if out.fault]
    assert faults and any(e.kind == "sync_timeout" for _, _, ev in trace for e in ev)


def test_stop_closes_the_lh_valves() -> None:
    st, trace = run(live(Q.Q1), Q.NONE, 0.0, _fb(Q.Q1), 200)
    assert st.phase == Phase.IDLE
    last = trace[-1][1]
    assert (last.lhp, last.lhr, last.diff_pist, last.diff_rod) == (C, C, False, False)


def test_a_stop_under_load_seals_the_loaded_chamber_first_then_runs_the_make_up_down() -> None:
    """Q2 at standstill under a pulling load (rod chamber at 200 bar): the loaded chamber's
    LH valve closes at once, the other chamber keeps its valve and its Diff valve while
    the make-up runs down linearly after ``close_time`` over ``rundown_time``; then IDLE,
    everything closed. From Q1 with the piston chamber loaded, the outflow valve (metering
    in Q1) is the one kept, fully open."""
    sy, row = P.sync, TABLE[Q.Q2]
    assert sy.rundown_time > 0.0 and row.lh_pist != C and row.diff_pist
    sens = _fb(Q.Q2, p_rod=200 * BAR, p_b=200 * BAR)
    n_close, n_down = round(sy.close_time / DT), round(sy.rundown_time / DT)
    st, trace = run(live(Q.Q2), Q.NONE, 0.0, sens, n_close + n_down + 5)
    closing = [out for _, out, _ in trace if out.phase == Phase.CLOSING]
    assert len(closing) == n_close + n_down
    for out in closing:
        assert (out.lhr, out.lhp, out.diff_pist, out.diff_rod) == (C, O, True, False)
    assert {out.motor for out in closing[:n_close]} == {Motor.ZERO}
    down = [out.v_motor for out in closing[n_close:] if out.motor == Motor.RUNDOWN]
    assert len(down) >= n_down - 1
    assert all(a > b for a, b in zip(down, down[1:], strict=False))
    assert down[0] <= 1.0 and down[-1] < 0.05
    assert st.phase == Phase.IDLE
    last = trace[-1][1]
    assert (last.lhp, last.lhr, last.diff_pist, last.diff_rod) == (C, C, False, False)


def test_a_stop_in_q1_under_a_pushing_load_keeps_the_rod_side_open_while_running_down(
) -> None:
    sens = _fb(Q.Q1, p_pist=200 * BAR, p_a=200 * BAR)
    st, trace = run(live(Q.Q1), Q.NONE, 0.0, sens, 20)
    assert {(out.lhp, out.lhr) for _, out, _ in trace} == {(C, O)}


def test_a_stop_without_a_run_down_closes_everything_at_once() -> None:
    import dataclasses

    p0 = dataclasses.replace(P, sync=dataclasses.replace(P.sync, rundown_time=0.0))
    st = live(Q.Q2)
    sens = _fb(Q.Q2, p_rod=200 * BAR, p_b=200 * BAR)
    st, out, _ = sq.step(st, SyncInputs(Q.NONE, 0.0, sens, False, 0.0), p0, DT)
    assert out.phase == Phase.CLOSING
    assert (out.lhp, out.lhr, out.diff_pist, out.diff_rod) == (C, C, False, False)


def test_hold_everything_closed_motor_zero() -> None:
    st, out, _ = sq.step(live(Q.Q2), SyncInputs(Q.Q2, 0.1, _fb(Q.Q2), True, 0.0), P, DT)
    assert out.phase == Phase.HOLD
    assert (out.lhp, out.lhr, out.diff_pist, out.diff_rod) == (C, C, False, False)
    assert out.motor == Motor.ZERO


def test_ramp_time_is_the_drive_bound_on_the_swap_speed_step() -> None:
    from eha_ctrl.paramfile import replace as preplace
    from eha_ctrl.speed_lead import ramp_time

    a, sp = P.actuator, P.speed
    for v in (0.05, 0.10, 0.15):
        w_hi, w_lo = a.area_piston * v / a.disp_rad, a.area_annulus * v / a.disp_rad
        by_torque = a.rotor_inertia * (w_hi - w_lo) / sp.torque_reserve
        by_power = a.rotor_inertia * (w_hi**2 - w_lo**2) / (2 * a.power_limit * sp.power_margin)
        assert ramp_time(v, P) == pytest.approx(max(by_torque, by_power))
        assert ramp_time(-v, P) == ramp_time(v, P)
    # the reference rig: torque-bound at 50 mm/s, power-bound at 150 mm/s
    assert [round(1e3 * ramp_time(v, P), 1) for v in (0.05, 0.10, 0.15)] == [5.9, 12.9, 29.0]
    heavy = preplace(P, {"actuator.rotor_inertia": 2 * a.rotor_inertia})
    assert ramp_time(0.1, heavy) == pytest.approx(2 * ramp_time(0.1, P))
    assert ramp_time(0.0, P) == 0.0


def test_speed_lead_is_a_line_in_the_ramp_time_within_the_break() -> None:
    from eha_ctrl.paramfile import replace as preplace
    from eha_ctrl.speed_lead import LEAD_SWITCHES, ramp_time

    p = preplace(P, {"sync.speed_lead_offset": [0.004, 0.031, -0.01, 0.0],
                     "sync.speed_lead_gain": [0.5, 1.0, 0.8, -2.0]})
    hi = P.actuator.diff_switch_time + P.sync.diff_margin
    for k, (a, b) in enumerate(LEAD_SWITCHES):
        sign = 1.0 if a in (Q.Q1, Q.Q2) else -1.0
        for v in (0.0, 0.03, 0.07, 0.12, 0.2):
            line = p.sync.speed_lead_offset[k] + p.sync.speed_lead_gain[k] * ramp_time(v, p)
            assert sq.speed_lead_for(a, b, sign * v, p) == pytest.approx(min(hi, max(0.0, line)))
    assert sq.speed_lead_for(Q.Q2, Q.Q1, 0.1, p) == hi  # beyond the BREAK: at once
    assert sq.speed_lead_for(Q.Q4, Q.Q3, -0.1, p) == 0.0  # below 0: at the make
    # a heavier rotor ramps longer: the lead of a rising line grows with it
    heavy = preplace(p, {"actuator.rotor_inertia": 1.5 * P.actuator.rotor_inertia})
    assert sq.speed_lead_for(Q.Q1, Q.Q2, 0.1, heavy) > sq.speed_lead_for(Q.Q1, Q.Q2, 0.1, p)


@pytest.mark.parametrize(("a", "b", "v"), [(Q.Q1, Q.Q2, 0.15), (Q.Q2, Q.Q1, 0.15),
                                           (Q.Q3, Q.Q4, -0.15), (Q.Q4, Q.Q3, -0.1)])
def test_force_switch_changes_the_speed_its_lead_before_the_diff_make(
        a: Q, b: Q, v: float) -> None:
    """The motor takes the target's area formula speed_lead_for before MAKE begins, and
    both Diff valves are never commanded open together."""
    st, trace = run(live(a), b, v, _fb(a), 300)
    outs = [out for _, out, _ in trace]
    k_make = next(i for i, o in enumerate(outs) if o.phase == Phase.MAKE)
    k_speed = next(i for i, o in enumerate(outs) if o.motor_quadrant == b)
    lead = sq.speed_lead_for(a, b, v, P)
    assert (k_make - k_speed) * DT == pytest.approx(lead, abs=1.5 * DT)
    assert all(o.motor_quadrant == b for o in outs[k_speed:])
    assert not any(o.diff_pist and o.diff_rod for o in outs)


