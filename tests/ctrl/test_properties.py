"""Property tests of the synchroniser and the composed controller's interlocks."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from eha_ctrl import sequencer as sq
from eha_ctrl.controller import Controller
from eha_ctrl.sequencer import SyncInputs, SyncState
from eha_ctrl.types import Motor, Phase, Request, Valve
from eha_ctrl.types import Quadrant as Q
from tests.ctrl.helpers import BAR, P, sensors

DT = 1e-3
C = Valve.CLOSED

pressure = st.floats(1.0 * BAR, 250 * BAR)
step_input = st.tuples(
    st.sampled_from(list(Q)),                       # requested quadrant
    st.floats(-0.2, 0.2),                           # v_req
    pressure, pressure, pressure, pressure,         # p_pist, p_rod, p_a, p_b
    st.booleans(),                                  # hold
    st.integers(1, 40),                             # periods to hold this input
)


@given(st.lists(step_input, min_size=1, max_size=25))
def test_never_opens_on_a_loaded_chamber_before_prepressurisation(seq) -> None:
    s = SyncState()
    fb_p = fb_r = False
    for req, v, pp, pr, pa, pb, hold, n in seq:
        sens = sensors(p_pist=pp, p_rod=pr, p_a=pa, p_b=pb, diff_pist_fb=fb_p, diff_rod_fb=fb_r)
        for k in range(n):
            prev = s
            s, out, _ = sq.step(s, SyncInputs(req, v, sens, hold, k * DT), P, DT)
            if prev.lhp == C and out.lhp != C:
                assert sq.may_open(sens, True, P)
            if prev.lhr == C and out.lhr != C:
                assert sq.may_open(sens, False, P)
            fb_p, fb_r = out.diff_pist, out.diff_rod
            sens = sens._replace(diff_pist_fb=fb_p, diff_rod_fb=fb_r)


@given(st.lists(step_input, min_size=1, max_size=25))
def test_never_both_diff_valves_and_break_before_make(seq) -> None:
    s = SyncState()
    prev_p = prev_r = False
    for req, v, pp, pr, pa, pb, hold, n in seq:
        for k in range(n):
            sens = sensors(p_pist=pp, p_rod=pr, p_a=pa, p_b=pb, diff_pist_fb=prev_p,
                           diff_rod_fb=prev_r)
            s, out, _ = sq.step(s, SyncInputs(req, v, sens, hold, k * DT), P, DT)
            assert not (out.diff_pist and out.diff_rod)
            # a Diff valve opens only in a period after the other one was commanded closed
            if out.diff_pist and not prev_p:
                assert not prev_r
            if out.diff_rod and not prev_r:
                assert not prev_p
            if out.phase == Phase.HOLD:
                assert out.motor == Motor.ZERO and not (out.diff_pist or out.diff_rod)
            prev_p, prev_r = out.diff_pist, out.diff_rod


fault_input = st.tuples(
    st.floats(-0.15, 0.15),                       # v request
    st.sampled_from([0.0, 0.0, 0.0, 1.0]),         # pressure-stream age (1 s = stale)
    st.sampled_from([0.0, 0.0, 0.5]),              # request age
    st.booleans(),                                 # reset
    st.integers(1, 30),
)


@given(st.lists(fault_input, min_size=1, max_size=20))
def test_controller_never_leaves_hold_without_a_reset(seq) -> None:
    ctl = Controller(P)
    state = ctl.initial_state()
    was_hold = False
    for v, age_p, age_r, reset, n in seq:
        sens = sensors(p_pist=40 * BAR, age_pressure=age_p)
        for _ in range(n):
            state, cmd, status, _ = ctl.step(state, sens, Request(v, reset=reset, age=age_r))
            if was_hold and not status.hold:
                assert reset and age_p == 0.0 and age_r == 0.0
            if status.hold:
                assert cmd.i_lh_pist == 0.0 and cmd.i_lh_rod == 0.0
                assert not (cmd.diff_pist or cmd.diff_rod)
                assert cmd.speed == 0.0
            was_hold = status.hold


def _incomplete(rec: object, path: str = "") -> list[str]:
    """Named tuples within ``rec`` that lack fields (``new_record`` does not count them)."""
    fields = getattr(type(rec), "_fields", None)
    if fields is None:
        return []
    bad = [f"{path or type(rec).__name__}: {len(rec)} of {len(fields)} fields"] \
        if len(rec) != len(fields) else []
    for name, value in zip(fields, rec, strict=False):
        bad += _incomplete(value, f"{path or type(rec).__name__}.{name}")
    return bad


@given(st.lists(st.tuples(st.floats(-0.15, 0.15), pressure, pressure, st.booleans(),
                          st.integers(1, 60)), min_size=1, max_size=12))
def test_every_record_a_step_builds_has_all_its_fields(seq) -> None:
    ctl = Controller(P)
    state = ctl.initial_state()
    for v, pp, pr, reset, n in seq:
        sens = sensors(p_pist=pp, p_rod=pr, p_a=pr, p_b=pr)
        for _ in range(n):
            state, cmd, status, _ = ctl.step(state, sens, Request(v, reset=reset))
            assert not (_incomplete(state) + _incomplete(cmd) + _incomplete(status))
