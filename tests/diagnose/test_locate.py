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


def _noisy_rec(n: int = 8000, sigma: float = 1e-3, seed: int = 3) -> Recording:
    """A smooth measured channel with white sensor noise of ``sigma``, and a step channel."""
    t = np.arange(n) * 1e-3
    x = 0.1 * np.sin(2 * np.pi * 0.4 * t) + np.random.default_rng(seed).normal(0, sigma, n)
    valve = ((t % 2.0) > 1.3).astype(float)  # on/off, 7 edges
    return Recording.from_arrays({"t": t, "x": x, "valve": valve},
                                 {"t": "s", "x": "m", "valve": "-"}, source="<noisy>")


def test_a_residual_that_follows_an_unused_channel_late_is_found_at_its_lag() -> None:
    n, lag = 5000, 200  # samples: 0.2 s
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(4)
    cmd = np.repeat(rng.integers(0, 2, n // 50), 50).astype(float)  # random, 50 ms slots
    rec = Recording.from_arrays({"t": t, "x": np.sin(t), "cmd": cmd},
                                {"t": "s", "x": "m", "cmd": "-"}, source="<lag>")
    r = np.zeros(n)
    r[lag:] = 1e-3 * (cmd[:-lag] - 0.5)
    r += rng.normal(0, 2e-4, n)
    out = loc.unused_channel_check({"x": r}, rec, used={"x", "t"})[0]
    assert out["lag_s"] == pytest.approx(0.2, abs=2e-3)
    assert out["corr_lag"] > 0.8 and abs(out["corr_level"]) < 0.2
    assert out["flag"]


def test_residual_energy_locked_to_the_edges_of_an_unused_channel_is_flagged() -> None:
    rec = _noisy_rec()
    rng = np.random.default_rng(5)
    r = rng.normal(0, 1e-4, rec.n)
    for i in loc.events(rec["valve"]):
        r[i:i + 40] += 5e-3 * np.exp(-np.arange(min(40, rec.n - i)) / 10.0)  # a kick per switch
    out = loc.unused_channel_check({"x": r}, rec, used={"x", "t"})[0]
    assert out["n_events"] == 7
    assert out["event_time_pct"] < 25.0 and out["event_energy_pct"] > 90.0
    assert out["flag"]
    calm = loc.unused_channel_check({"x": rng.normal(0, 1e-4, rec.n)}, rec, used={"x", "t"})[0]
    assert not calm["flag"]
    assert calm["event_energy_pct"] == pytest.approx(calm["event_time_pct"], abs=5.0)


def test_noise_floor_of_a_smooth_signal_is_its_sensor_noise() -> None:
    for sigma in (1e-4, 1e-3, 1e-2):
        assert loc.noise_floor(_noisy_rec(sigma=sigma)["x"]) == pytest.approx(sigma, rel=0.1)


def test_a_residual_at_the_noise_is_explained_and_a_structured_one_is_not() -> None:
    rec = _noisy_rec(sigma=1e-3)
    rng = np.random.default_rng(6)
    white = rng.normal(0, 1e-3, rec.n)  # what a right model leaves: the sensor's noise
    assert loc.unexplained({"x": white}, rec) == []
    bump = white.copy()
    bump[4000:4600] += 6e-3  # 8 % of the channel's spread, for 0.6 s
    got = loc.unexplained({"x": bump}, rec)
    assert [u["channel"] for u in got] == ["x"]
    (a, b), = got[0]["windows"]
    assert 3.8 <= a <= 4.0 and 4.6 <= b <= 4.8
    assert got[0]["share_pct"] > 60.0 and got[0]["rms_ratio"] > 1.0
    assert "noise floor" in got[0]["why"]
    tiny = white.copy()
    tiny[4000:4600] += 5e-4  # below 1 % of the spread: of no consequence
    assert loc.unexplained({"x": tiny}, rec) == []
