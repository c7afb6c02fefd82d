"""Analytic oracles for the component laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.plant.laws import (
    check_valve,
    gas_energy,
    gas_pressure,
    liquid_pressure,
    orifice,
    reg_sqrt,
    relief,
)

B, PREF, PCAV, PVAP = 1.2e9, 1e5, 0.5e5, 2e3


@pytest.mark.parametrize("dp", [1e5, 5e5, 20e5, 200e5])
def test_orifice_turbulent_far_from_zero(dp: float) -> None:
    k = 6.667e-4 / math.sqrt(5e5)  # 40 L/min at 5 bar
    q = orifice(k, 1.0, dp, 1e4)
    assert q == pytest.approx(k * math.sqrt(dp), rel=3e-3 if dp < 2e5 else 1e-4)
    assert orifice(k, 1.0, -dp, 1e4) == pytest.approx(-q)
    assert orifice(k, 0.5, dp, 1e4) == pytest.approx(0.5 * q)


def test_orifice_rated_point() -> None:
    k = 6.667e-4 / math.sqrt(5e5)
    assert orifice(k, 1.0, 5e5, 1e4) * 60e3 == pytest.approx(40.0, rel=1e-3)  # L/min


def test_regularised_root_is_laminar_and_smooth_at_zero() -> None:
    lam = 1e4
    assert reg_sqrt(0.0, lam) == 0.0
    slope = reg_sqrt(1.0, lam) / 1.0
    assert slope == pytest.approx(1.0 / math.sqrt(lam), rel=1e-6)
    xs = np.linspace(-5 * lam, 5 * lam, 2001)
    ys = np.array([reg_sqrt(x, lam) for x in xs])
    assert np.all(np.diff(ys) > 0)  # strictly monotone: well posed for Newton


def test_check_valve_blocks_reverse_and_cracks() -> None:
    k = 6.667e-4 / math.sqrt(1e5)
    assert check_valve(k, 0.3e5, 0.5e5, -100e5, 1e4) == pytest.approx(0.0, abs=1e-15)
    # 0.2 bar below cracking: less than 0.1 % of the rated 40 L/min weeps through
    assert check_valve(k, 0.3e5, 0.5e5, 0.1e5, 1e4) < 1e-3 * 6.667e-4
    # fully open above cracking + full_open_dp (0.25 % off sqrt: the laminar regularisation)
    assert check_valve(k, 0.3e5, 0.5e5, 1.0e5, 1e4) == pytest.approx(k * math.sqrt(1e5), rel=3e-3)


def test_relief_closed_below_setting_open_above() -> None:
    assert relief(6.667e-10, 250e5, 249e5) < 1e-9  # < 0.06 cm^3/min 1 bar below the setting
    assert relief(6.667e-10, 250e5, 240e5) < 1e-20
    assert relief(6.667e-10, 250e5, 260e5) == pytest.approx(6.667e-10 * 10e5, rel=1e-3)


@pytest.mark.parametrize("p_abs", [1.0e5, 3e5, 50e5, 300e5])
def test_liquid_law_inverts_the_bulk_modulus(p_abs: float) -> None:
    vol = 1e-4
    oil = vol * math.exp((p_abs - PREF) / B)
    p = liquid_pressure(oil, vol, B, PREF, 0.0, 1.4, PCAV, PVAP)
    assert p == pytest.approx(p_abs, rel=1e-9)


def test_liquid_law_never_below_vapour_pressure() -> None:
    vol = 1e-4
    ps = [liquid_pressure(vol * f, vol, B, PREF, 0.0, 1.4, PCAV, PVAP) for f in
          (1.0, 0.99999, 0.9999, 0.99, 0.5, 1e-3)]
    assert all(p >= PVAP for p in ps)
    assert all(a >= b for a, b in zip(ps, ps[1:], strict=False))  # monotone in the fill ratio
    assert ps[-1] == pytest.approx(PVAP, rel=1e-6)


def test_entrained_air_softens_the_oil() -> None:
    vol = 1e-4
    oil = vol * math.exp((50e5 - PREF) / B)
    p_air = liquid_pressure(oil, vol, B, PREF, 0.01, 1.4, PCAV, PVAP)
    assert PREF < p_air < 50e5
    # the equation of state: lr = (p-pref)/B + air*(1-(pref/p)^(1/n))
    lr = (p_air - PREF) / B + 0.01 * (1 - (PREF / p_air) ** (1 / 1.4))
    assert lr == pytest.approx(math.log(oil / vol), rel=1e-9)


def test_adiabatic_accumulator() -> None:
    vg, p0, n = 2e-3, 2.137e5, 1.4
    for oil in (0.1e-3, 0.3e-3, 0.6e-3):
        p = gas_pressure(oil, vg, p0, n, 5e-5, B, PCAV, PVAP)
        assert p * (vg - oil) ** n == pytest.approx(p0 * vg**n, rel=1e-12)
    # stored energy is the integral of p dV
    oil = 0.4e-3
    xs = np.linspace(0.0, oil, 4001)
    ps = np.array([gas_pressure(x, vg, p0, n, 5e-5, B, PCAV, PVAP) for x in xs])
    assert gas_energy(oil, vg, p0, n) == pytest.approx(np.trapezoid(ps, xs), rel=1e-6)
    # an empty bladder: the lines decompress, never below vapour pressure
    assert PVAP <= gas_pressure(-1e-6, vg, p0, n, 5e-5, B, PCAV, PVAP) < p0
