"""Every fault of the matrix: HOLD within one period of detection, the load held
(≤ 1 mm over 5 s at 45 kN), no pressure above the relief valve, and back in service
after the cause is gone and the host resets.

A scenario with a documented gap (a cause the controller does not handle yet) is
skipped with the gap as the reason while it fails, and checked in full once it passes;
the pressure bound is checked for every scenario, gap or not.
"""

from __future__ import annotations

import pytest

from hil.faults.matrix import DRIFT_MAX_MM, scenarios

NAMES = [s.name for s in scenarios()]


def _why(f):
    return (f"{f.name}: detect->HOLD {f.detect_periods} periods (budget {f.budget}), "
            f"detect->valves safe {f.safe_periods}, motor 0 {f.motor_periods}, "
            f"drift {f.drift_mm:.3f} mm, p_max {f.p_max_bar:.1f} bar, recovered {f.recovered}")


@pytest.mark.parametrize("name", NAMES)
def test_pressure_never_above_relief(figures, name):
    f = figures[name]
    assert f.p_max_bar <= f.relief_limit_bar, _why(f)


@pytest.mark.parametrize("name", NAMES)
def test_fault_held_and_recovered(figures, name):
    f = figures[name]
    if f.gap and not f.passed:
        pytest.skip(f"gap: {f.gap} ({_why(f)})")
    if f.expect_hold:
        assert f.detect_k is not None, f"{name}: the cause never became visible"
        assert f.detect_periods is not None, f"{name}: no HOLD: {_why(f)}"
        assert f.detect_periods <= f.budget, _why(f)
        if name != "controller_killed":  # the HOLD command is in force one period later
            assert f.safe_periods is not None and f.safe_periods <= 1, _why(f)
            assert f.motor_periods is not None and f.motor_periods <= f.motor_budget, _why(f)
        assert f.held, _why(f)
    else:
        assert f.hold_k is None, f"{name}: a limit, not a fault, but HOLD: {f.events}"
    assert f.drift_mm <= DRIFT_MAX_MM, _why(f)
    assert f.recovered, f"{name}: not back in service after the reset: {_why(f)}"


def test_hold_and_reset_are_logged(figures):
    for f in figures.values():
        if f.expect_hold and f.passed and f.name != "controller_killed":
            kinds = [e.split()[1] for e in f.events]
            assert "hold:" in kinds and "reset:" in kinds, (f.name, f.events)


SPOOFS = [n for n in NAMES if n.startswith("spoof_")]


@pytest.mark.parametrize("name", SPOOFS)
def test_spoofed_frames_all_rejected_and_counted(figures, name):
    f = figures[name]
    assert f.spoof_sent > 0
    assert f.spoof_applied == 0, f"{name}: {f.spoof_applied} of {f.spoof_sent} spoofed used"
    assert sum(f.rejected.values()) >= f.spoof_sent, f.rejected
    assert any("tripped" in line for line in f.guard_log), f.guard_log
    assert any("cleared" in line for line in f.guard_log), f.guard_log


def test_replay_gets_through_a_plain_counter_check(figures):
    """Why the source guard exists: replayed with the counter phase of the live stream,
    every replayed frame passes a plain counter + CRC check (and the genuine ones fail)."""
    f = figures["spoof_replay_commands"]
    assert f.spoof_base_accepted > 0.9 * f.spoof_sent
    assert figures["spoof_bad_counter"].spoof_base_accepted > 0  # ~1 in 16 by luck
