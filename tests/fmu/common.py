"""What the FMU tests share: the suite case they run and why they are skipped."""

from __future__ import annotations

#: why the tests of this folder are skipped without the extra (each module asks first)
REASON = "the FMU tests need the extra 'fmu' (pip install 'eha-ctrl[fmu]')"
#: the suite case both FMUs are checked on (a velocity reversal Q1 -> Q4 at -30 kN) and
#: its periods: rest, ramp, hold and the reversal
CASE = "vr_F-30kN_v+100"
PERIODS = 1900
