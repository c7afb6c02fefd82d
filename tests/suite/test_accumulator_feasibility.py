"""The accumulator's verdict of a suite case (``beyond_accumulator``): from the rig's
parameters and the request alone, the oil the case's extension needs against the oil the
accumulator held at the start. Proven against the plant's own accumulator: a force
reversal extending at 150 mm/s, with the precharge raised until the verdict turns, goes
to HOLD on ACC_LOW exactly where the verdict says the oil runs out (the real closed loop
on the reference rig)."""

from __future__ import annotations

import pytest

from eha_ctrl import paramfile
from hil.plant.params import load_rig
from hil.suite.cases import load_suite
from hil.suite.runner import run_case

CASE = load_suite().case("fr_Q1-Q2_v+150_dF0")


@pytest.mark.parametrize(("precharge", "beyond"), [(1.12, False), (1.16, True)])
def test_the_accumulator_runs_empty_where_the_verdict_says(precharge: float,
                                                           beyond: bool) -> None:
    base = load_rig()
    rig = paramfile.replace(base, {"accumulator.precharge": precharge
                                   * base.accumulator.precharge}, source="precharge")
    met, _ = run_case(CASE, rig=rig)
    assert met["beyond_accumulator"] is beyond
    need, held = met["accumulator_oil_needed_l"], met["accumulator_oil_held_l"]
    assert (need >= held) is beyond
    assert abs(need - held) < 0.03  # within 30 mL of the edge on both sides
    if beyond:
        assert met["hold_cause"] is not None and "ACC_LOW" in met["hold_cause"]
    else:
        assert met["hold_cause"] is None and met["passed"], met["fail_reasons"]


def test_the_reference_rig_holds_enough_oil_for_the_case() -> None:
    met, _ = run_case(CASE)
    assert met["beyond_accumulator"] is False
    # 2 L of gas precharged to 2 bar at 20 degC, at 3 bar: (1 - (p0/3 bar)^(1/1.4)) * 2 L
    rig = load_rig()
    held = rig.accumulator.gas_volume * (1 - (rig.gas_precharge / 3e5) ** (1 / 1.4)) * 1e3
    assert met["accumulator_oil_held_l"] == pytest.approx(held, rel=0.01)
