"""What the implicit state implies: chamber volumes [m^3], pressures [Pa], stored energy [J].

The hydraulic states are *oil volumes* at reference pressure (conserved quantities);
the absolute pressures follow from the equations of state in :mod:`hil.plant.laws`,
so oil is conserved to round-off and cavitation needs no special case.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.laws import gas_energy, gas_pressure, liquid_energy, liquid_pressure
from hil.plant.pack import (
    K_AA,
    K_AIR,
    K_ALA,
    K_ALP,
    K_AP,
    K_B,
    K_J,
    K_KSTOP,
    K_LSTROKE,
    K_MPIST,
    K_MRIG,
    K_NAIR,
    K_NGAS,
    K_P0,
    K_PCAV,
    K_PREF,
    K_PVAP,
    K_STROKE,
    K_V0,
    K_VGAS,
    K_VL0,
    K_VLINE,
    K_VPORT,
)


@njit(cache=True, inline="always")
def chamber_volumes(x: float, p: np.ndarray) -> tuple[float, float, float, float]:
    """Volumes [m^3] of piston, rod and the two load-cylinder chambers at rod position x."""
    vmin = 1e-3 * p[K_V0]
    vp = p[K_V0] + p[K_AP] * x
    vr = p[K_V0] + p[K_AA] * (p[K_STROKE] - x)
    xl = x + 0.5 * (p[K_LSTROKE] - p[K_STROKE])
    v1 = p[K_VL0] + p[K_ALP] * xl
    v2 = p[K_VL0] + p[K_ALA] * (p[K_LSTROKE] - xl)
    return max(vp, vmin), max(vr, vmin), max(v1, vmin), max(v2, vmin)


@njit(cache=True, inline="always")
def pressures(y: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Fill out[A_P_PIST..A_P_L2] with the absolute pressures [Pa] of state y."""
    vp, vr, v1, v2 = chamber_volumes(y[L.X], p)
    b, pref, air, nair = p[K_B], p[K_PREF], p[K_AIR], p[K_NAIR]
    pcav, pvap = p[K_PCAV], p[K_PVAP]
    out[L.A_P_PIST] = liquid_pressure(y[L.OIL_PIST], vp, b, pref, air, nair, pcav, pvap)
    out[L.A_P_ROD] = liquid_pressure(y[L.OIL_ROD], vr, b, pref, air, nair, pcav, pvap)
    out[L.A_P_A] = liquid_pressure(y[L.OIL_A], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    out[L.A_P_B] = liquid_pressure(y[L.OIL_B], p[K_VPORT], b, pref, air, nair, pcav, pvap)
    out[L.A_P_LP] = gas_pressure(
        y[L.OIL_LP], p[K_VGAS], p[K_P0], p[K_NGAS], p[K_VLINE], b, pcav, pvap
    )
    out[L.A_P_L1] = liquid_pressure(y[L.OIL_L1], v1, b, pref, 0.0, nair, pcav, pvap)
    out[L.A_P_L2] = liquid_pressure(y[L.OIL_L2], v2, b, pref, 0.0, nair, pcav, pvap)


@njit(cache=True)
def stored_energy(y: np.ndarray, p: np.ndarray) -> float:
    """Energy stored in the plant [J]: kinetic, rotational, gas, oil compression, end stop."""
    alg = np.empty(L.NALG)
    pressures(y, p, alg)
    vp, vr, v1, v2 = chamber_volumes(y[L.X], p)
    b, pref = p[K_B], p[K_PREF]
    e = 0.5 * (p[K_MPIST] + p[K_MRIG]) * y[L.V] ** 2 + 0.5 * p[K_J] * y[L.OMEGA] ** 2
    e += gas_energy(y[L.OIL_LP], p[K_VGAS], p[K_P0], p[K_NGAS])
    e += liquid_energy(y[L.OIL_PIST], vp, alg[L.A_P_PIST], b, pref)
    e += liquid_energy(y[L.OIL_ROD], vr, alg[L.A_P_ROD], b, pref)
    e += liquid_energy(y[L.OIL_A], p[K_VPORT], alg[L.A_P_A], b, pref)
    e += liquid_energy(y[L.OIL_B], p[K_VPORT], alg[L.A_P_B], b, pref)
    e += liquid_energy(y[L.OIL_L1], v1, alg[L.A_P_L1], b, pref)
    e += liquid_energy(y[L.OIL_L2], v2, alg[L.A_P_L2], b, pref)
    x = y[L.X]
    if x > p[K_STROKE]:
        e += 0.5 * p[K_KSTOP] * (x - p[K_STROKE]) ** 2
    elif x < 0.0:
        e += 0.5 * p[K_KSTOP] * x * x
    return e
