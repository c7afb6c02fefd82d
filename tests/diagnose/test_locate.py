"""Residual location: windows, regimes, unused channels."""

from __future__ import annotations

import numpy as np
import pytest

from diagnosis import locate as loc
from diagnosis.regimes import MotionThresholds, motion_regimes
from recordings import Recording


def _rec(n: int = 5000) -> Recording:
    t = np.arange(n) * 1e-3
    x = 0.1 * np.sin(2 * np.pi * 0.4 * t)
    lamp = (np.sin(2 * np.pi * 0.13 * t) > 0).astype(float)
    return Recording.from_arrays({"t": t, "x": x, "lamp": lamp},
                                 {"t": "s", "x": "m", "lamp": "-"}, source="<loc>")


def test_windows_find_a_burst_and_shares_are_percent() -> None:
    rec = _rec()
    r = np.random.default_rng(0).normal(0, 1e-3, rec.n)
    r[3000:3050] += 0.1
    w = loc.windows({"x": r}, rec)
    assert w[0].start_s <= 3.0 and w[0].end_s >= 3.049
    assert w[0].share_pct > 90.0
    assert all(a.share_pct >= b.share_pct for a, b in zip(w, w[1:], strict=False))


def test_regime_table_shows_residual_at_reversals() -> None:
    rec = _rec()
    reg = motion_regimes(rec, "x", MotionThresholds())
    v = np.gradient(rec["x"], rec.dt)
    r = 1e-3 * np.exp(-(v / 0.01) ** 2)  # a residual living near v = 0
    rows = {(row.regime, row.channel): row for row in loc.regime_table({"x": r}, rec, reg)}
    assert rows[("velocity reversal", "x")].concentration > 3.0
    assert rows[("speed high", "x")].concentration < 0.1
    assert rows[("moving +", "x")].samples_pct == pytest.approx(
        rows[("moving -", "x")].samples_pct, abs=2.0)


def test_nrmse_definition() -> None:
    meas = np.array([0.0, 2.0, 0.0, 2.0])
    assert loc.nrmse(np.full(4, 0.5), meas) == pytest.approx(50.0)


def test_unused_channel_lining_up_with_the_residual_is_flagged() -> None:
    rec = _rec()
    r = 1e-3 * rec["lamp"] + np.random.default_rng(1).normal(0, 1e-4, rec.n)
    out = loc.unused_channel_check({"x": r}, rec, used={"x", "t"})
    assert out[0]["channel"] == "lamp" and out[0]["flag"]
    r2 = np.random.default_rng(2).normal(0, 1e-4, rec.n)
    assert not loc.unused_channel_check({"x": r2}, rec, used={"x", "t"})[0]["flag"]
