"""Suite subset (Q1..Q4 switches) in lockstep: CiA 402 inverter + DBC-mapped valve driver
give the own protocol's quadrant sequences, verdicts and metrics.

The whole suite: ``.venv/bin/python tests/drives/compare.py --all -j 2``.
Remaining differences come from resolution alone (the timing is the same: synchronous
RPDO acts on the next SYNC as the own command frame does at the next period): speed
0.1 rpm per increment (own: 0.25 rpm), torque limit 0.02 N*m (per mille of 20 N*m; own
0.01 N*m), valve currents 1 mA (own 0.1 mA).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare import SUBSET, compare_case  # noqa: E402

#: largest accepted |drives - own| per metric (measured on the subset: 0.0093 mm/s,
#: 0.0024 mm/s, 0.0078 bar, 0.1 J, 0.2 J)
TOLERANCE = {"peak_velocity_deviation_mm_s": 0.05, "rms_velocity_deviation_mm_s": 0.02,
             "late_velocity_deviation_mm_s": 0.05, "settling_time_s": 0.002,
             "rest_s": 0.002, "min_abs_pressure_bar": 0.05, "peak_pressure_bar": 0.1,
             "energy_electric_J": 1.0, "energy_loss_J": 1.0}


@pytest.mark.parametrize("name", SUBSET)
def test_same_sequence_and_metrics_as_the_own_protocol(name: str) -> None:
    r = compare_case(name)
    assert r["own"] == r["expected"]
    assert r["drives"] == r["own"]
    assert r["drives_passed"] == r["own_passed"] is True
    for k, tol in TOLERANCE.items():
        d = r["diff"][k]
        assert d is not None and abs(d) <= tol, (k, d, r["own_metrics"][k])
