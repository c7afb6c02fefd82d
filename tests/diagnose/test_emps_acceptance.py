"""Acceptance on the real EMPS recording (read from the shared data directory).

Nominal model: mass + viscous friction only, its two parameters fitted (calibrated) on
the training part, so that what remains is what that structure cannot explain.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from diagnosis.diagnosis import Diagnosis, diagnose
from diagnosis.emps import load_model
from recordings import from_emps_mat

EMPS = Path("/work/shared/data/emps/DATA_EMPS.mat")
FC_PUBLISHED = 20.39  # [N]
OFFSET_PUBLISHED = -3.16  # [N]


@pytest.fixture(scope="module")
def diagnosis() -> Diagnosis:
    if not EMPS.is_file():
        pytest.skip(f"EMPS data not found at {EMPS} (it is not part of the repository)")
    # with the nominal parameters free, coulomb + offset is a pair: two effects suffice
    return diagnose(load_model(), from_emps_mat(EMPS), calibrate=True, max_effects=2)


def _row(d: Diagnosis, regime: str, channel: str, after: bool = False):
    rows = d.after.regimes if after else d.before.regimes
    return next(r for r in rows if r.regime == regime and r.channel == channel)


@pytest.mark.slow
def test_mismatch_is_located_around_velocity_reversals(diagnosis: Diagnosis) -> None:
    for ch in ("qm", "vir"):
        rev = _row(diagnosis, "velocity reversal", ch)
        high = _row(diagnosis, "speed high", ch)
        assert rev.concentration > 1.5, ch
        assert rev.nrmse_pct > 1.5 * high.nrmse_pct, ch


@pytest.mark.slow
def test_coulomb_friction_and_offset_are_found(diagnosis: Diagnosis) -> None:
    found = {e["id"]: e for e in diagnosis.effects}
    assert {"coulomb_friction", "force_offset"} <= set(found)
    fc = found["coulomb_friction"]["params"]["Fc"]["value"]
    assert fc == pytest.approx(FC_PUBLISHED, rel=0.05)
    off = found["force_offset"]["params"]["F0"]["value"]
    assert off == pytest.approx(OFFSET_PUBLISHED, rel=0.15)


@pytest.mark.slow
def test_position_error_drops_by_at_least_half(diagnosis: Diagnosis) -> None:
    assert diagnosis.after.errors["qm"] <= 0.5 * diagnosis.before.errors["qm"]
    assert diagnosis.after.heldout_errors["qm"] <= 0.5 * diagnosis.before.heldout_errors["qm"]
    assert _row(diagnosis, "velocity reversal", "vir", after=True).nrmse_pct < \
        0.5 * _row(diagnosis, "velocity reversal", "vir").nrmse_pct
