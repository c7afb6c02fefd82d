"""No chattering at any force step: a force reversal anywhere in the operating range, with
any force step dF >= 0 (also inside the hysteresis band, where a load sits between both
edges), switches the quadrant at most once, and exactly once where the load crosses the
band. The real closed loop (controller, firmware models, plant with its force-controlled
load) on the reference rig; hypothesis draws the cases."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from hil.plant.params import load_rig
from hil.suite.cases import DEFAULT_TIMING, Case, CaseSpec, Timing
from hil.suite.random_suite import MARGIN, SWITCHES, _excursion, _Physics
from hil.suite.runner import run_case

RIG = load_rig()
PHYS = _Physics(RIG)
TIMING = Timing(**DEFAULT_TIMING)


def _case(switch: int, speed: float, df: float) -> tuple[Case, float, float]:
    """The force reversal, and the load pressure in motion before and after the step."""
    a, b, d = SWITCHES[switch]
    v0 = round(d * speed, 4)
    f_mean = round(PHYS.friction(v0) - PHYS.area * PHYS.band_middle(v0), 1)
    sign = 1.0 if (a, b) in (("Q1", "Q2"), ("Q4", "Q3")) else -1.0
    spec = dict(name="chatter", group="g", kind="force_reversal", v0=v0, force=0.0,
                f_mean=f_mean, df=df, df_sign=sign, x0=0.0, rest=False,
                expected=(a, b) if df > 0 else (a,))
    lo, hi = _excursion(CaseSpec(**spec), TIMING)
    spec["x0"] = round(0.5 * (PHYS.x_lo - lo + PHYS.x_hi - hi), 4)  # mid-stroke
    f0, f1 = f_mean - sign * df, f_mean + sign * df
    return Case(CaseSpec(**spec), TIMING), PHYS.p_load(v0, f0), PHYS.p_load(v0, f1)


@settings(max_examples=30)
@given(switch=st.integers(0, 3), speed=st.floats(0.035, 0.15),
       df=st.one_of(st.just(0.0), st.floats(0.0, 1.5e3), st.floats(0.0, 15e3)))
def test_a_force_reversal_switches_at_most_once_and_when_the_load_crosses_the_band(
        switch: int, speed: float, df: float) -> None:
    case, p0, p1 = _case(switch, speed, round(df, -1))
    met, _ = run_case(case)
    seq = met["sequence"]
    assert len(seq) <= 2, f"{case.spec}: chatter {seq}"
    lo, hi = sorted(PHYS.ext if case.spec.v0 > 0 else PHYS.ret)
    a, b = case.expected[0], SWITCHES[switch][1]
    inside = all(lo + MARGIN < p < hi - MARGIN for p in (p0, p1))
    across = min(p0, p1) < lo - MARGIN and max(p0, p1) > hi + MARGIN
    if inside:  # the load stays between the edges: whichever quadrant, no switch
        assert len(seq) == 1, f"{case.spec}: {seq} for p_load {p0:.0f} -> {p1:.0f} Pa"
    elif across:
        assert seq == [a, b], f"{case.spec}: {seq}"
    assert not met["hold_cause"], met["hold_cause"]
