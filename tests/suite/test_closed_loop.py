"""Closed loop in-process on the simulated rig: a representative subset of the suite,
and the supervisor's HOLD on a stale input with the load held."""

from __future__ import annotations

import math

import pytest

import hil.harness.closed_loop as cl
from eha_ctrl.types import Phase
from hil.suite.cases import load_suite
from hil.suite.runner import run_case

SUBSET = [
    "vr_F-30kN_v+100",      # Q1 -> Q4 with rest
    "vr_F+15kN_v-50",       # Q3 -> Q2 with rest
    "vr_F0kN_v+150",        # Q1 -> Q3 smooth
    "vr_F+30kN_v+100",      # Q2 -> Q3 linear
    "fr_Q4-Q3_v-50_dF5",    # force reversal, motor -> pump
    "fr_Q1-Q2_v+50_dF2",    # force reversal, pump -> motor
]


@pytest.mark.parametrize("name", SUBSET)
def test_suite_case_passes(name: str) -> None:
    m, trace = run_case(load_suite().case(name))
    assert m["sequence"] == m["expected_sequence"]
    assert m["extra_switches"] == 0
    assert m["passed"], m["fail_reasons"]
    assert m["min_abs_pressure_bar"] >= 1.2
    assert len(trace["t"]) > 100


def test_stale_pressure_stream_holds_the_load_until_reset(monkeypatch) -> None:
    orig = cl.sensors_of
    calls = {"n": 0}

    def stale(m):
        calls["n"] += 1
        s = orig(m)
        if 600 <= calls["n"] < 700:  # the pressure stream stops for 0.1 s at 0.6 s
            s = s._replace(age_pressure=1.0, p_pist=math.nan)
        return s

    monkeypatch.setattr(cl, "sensors_of", stale)
    res = cl.run(lambda t: 0.05 if t > 0.1 else 0.0, lambda t: -20e3, 1.2, x0=0.1,
                 reset_at=1.0)
    phase = res.status_of("phase")
    hold = res.status_of("hold")
    k_stale = 600
    assert hold[k_stale] == 1 and phase[k_stale] == Phase.HOLD
    # held from the fault until the reset at 1.0 s, although the stream is back at 0.7 s
    assert all(hold[k_stale:995] == 1)
    x_hold = res.x[k_stale + 50: 995]
    assert max(x_hold) - min(x_hold) < 1e-3  # the load stays where it is
    assert abs(res.v[900]) < 1e-3
    assert hold[-1] == 0  # left HOLD after the reset
    assert any(e.kind == "reset" for e in res.events)
