"""Hot oil or a worn pump: the ±45 kN suite cases on a rig with twice and three times the
data-sheet pump leakage, the controller at its nominal parameters (its leakage estimate
learns the rest). With the data-sheet leakage used as it stands, all twelve went to HOLD
at twice the leakage (the pre-pressurisation to 144 bar could not finish); at three times,
two of them at the stop (see ``sync.rundown_time``)."""

from __future__ import annotations

import pytest

from eha_ctrl import paramfile
from hil.plant.params import load_rig
from hil.suite.cases import load_suite
from hil.suite.runner import run_case

SUITE = load_suite()


@pytest.mark.slow
@pytest.mark.parametrize(("factor", "name"), [
    (2.0, "vr_F+45kN_v+100"), (2.0, "vr_F-45kN_v-50"), (2.0, "vr_F+45kN_v-150"),
    (3.0, "vr_F+45kN_v+100"), (3.0, "vr_F-45kN_v+150"),
    # the stop under +45 kN: went to HOLD on OVERPRESSURE (251 bar) while both LH valves
    # closed at once and the make-up stopped with them (``sync.rundown_time``)
    (3.0, "vr_F+45kN_v-50"), (3.0, "vr_F+45kN_v-100"),
])
def test_high_load_cases_pass_with_more_pump_leakage(factor: float, name: str) -> None:
    base = load_rig()
    rig = paramfile.replace(base, {"pump.leakage": factor * base.pump.leakage},
                            source=f"pump leakage x{factor}")
    met, _ = run_case(SUITE.case(name), rig=rig)
    assert met["hold_cause"] is None, met["hold_cause"]
    assert met["passed"], met["fail_reasons"]
