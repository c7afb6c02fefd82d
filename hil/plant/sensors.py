"""The rig's sensor nodes and the drives' feedback, sampled once a control period.

With ``sensors.pressure_bandwidth`` > 0 each pressure transmitter is a first-order
low-pass of that bandwidth, discretised exactly for a true pressure that is linear
between samples (first-order hold); 0 is an ideal transmitter. Each channel is the true
value (a pressure: its transmitter's output) with Gaussian noise (a seeded splitmix64
generator per plant, so runs repeat bit for bit), quantised to the sensor's resolution
and clipped to its range: pressures [Pa], rod position on the crossbeam [m], load-cell
force [N], motor speed [rad/s] and torque [N*m], DC-link voltage [V] and current [A],
coil currents [A], valve and inverter states.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.devices import HELD0
from hil.plant.laws import motor_loss
from hil.plant.pack import (
    K_COMP,
    K_LCU,
    K_LIDLE,
    K_LW,
    K_SFN,
    K_SFQ,
    K_SFR,
    K_SPB,
    K_SPN,
    K_SPQ,
    K_SPR,
    K_STQ,
    K_SWQ,
    K_SXN,
    K_SXQ,
    K_SXR,
    K_TIMEOUT,
    K_UDC,
)


def noise_state(seed: int) -> np.ndarray:
    """The state of the sensors' splitmix64 generator for ``seed`` (one uint64)."""
    return np.array([(seed * 0x9E3779B97F4A7C15 + 1) % 2**64], dtype=np.uint64)


@njit(cache=True)
def _splitmix(rng: np.ndarray) -> float:
    """The next uniform number in (0, 1) of the splitmix64 generator whose state is rng[0]."""
    z = rng[0] + np.uint64(0x9E3779B97F4A7C15)
    rng[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _gauss(rng: np.ndarray) -> float:
    """A standard normal number (Box-Muller on two uniform ones)."""
    u1 = _splitmix(rng)
    u2 = _splitmix(rng)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def _sense(value: float, noise: float, res: float, lo: float, hi: float, rng: np.ndarray) -> float:
    """value + noise (standard deviation), rounded to a multiple of res, clipped to [lo, hi]."""
    v = value
    if noise > 0.0:
        v += noise * _gauss(rng)
    if res > 0.0:
        v = res * math.floor(v / res + 0.5)
    return min(hi, max(lo, v))


#: the true pressures in the pressure sensors' order (M_P_PIST, M_P_ROD, M_P_A, M_P_B, M_P_ACC)
_P_TRUE = (L.A_P_PIST, L.A_P_ROD, L.A_P_A, L.A_P_B, L.A_P_LP)


@njit(cache=True)
def transmit(alg: np.ndarray, aux: np.ndarray, bandwidth: float, period: float) -> None:
    """Advance the five pressure transmitters by a sample: the true pressures of ``alg``
    through a first-order low-pass of ``bandwidth`` [Hz] sampled every ``period`` [s].
    Their outputs are kept in ``aux`` (``P_SENSED0``, sensors' order); the first sample
    starts them at rest."""
    if aux[L.P_SENSOR_READY] < 0.5:
        for i in range(5):
            u = alg[_P_TRUE[i]]
            aux[L.P_SENSED0 + i] = u
            aux[L.P_TRUE_PREV0 + i] = u
        aux[L.P_SENSOR_READY] = 1.0
        return
    r = 2.0 * math.pi * bandwidth * period  # the sample interval in time constants
    a = math.exp(-r)
    b1 = (1.0 - a) / r - a
    b0 = 1.0 - a - b1
    for i in range(5):
        u = alg[_P_TRUE[i]]
        aux[L.P_SENSED0 + i] = a * aux[L.P_SENSED0 + i] + b0 * u + b1 * aux[L.P_TRUE_PREV0 + i]
        aux[L.P_TRUE_PREV0 + i] = u


@njit(cache=True)
def measure(y: np.ndarray, aux: np.ndarray, alg: np.ndarray, p: np.ndarray, rng: np.ndarray,
            meas: np.ndarray, period: float) -> None:
    """Sensor nodes and drive feedback: range, noise, quantisation (sampled once a period
    of ``period`` [s]; the pressure transmitters' bandwidth, :func:`transmit`)."""
    pr_, pn, pq = p[K_SPR], p[K_SPN], p[K_SPQ]
    if p[K_SPB] > 0.0:
        transmit(alg, aux, p[K_SPB], period)
        for i in range(5):
            meas[L.M_P_PIST + i] = _sense(aux[L.P_SENSED0 + i], pn, pq, 0.0, pr_, rng)
    else:
        for i in range(5):
            meas[L.M_P_PIST + i] = _sense(alg[_P_TRUE[i]], pn, pq, 0.0, pr_, rng)
    # the position sensor sits on the crossbeam: the coupling's deflection adds to x
    x_beam = y[L.X] + p[K_COMP] * alg[L.A_F_LC] if p[K_COMP] > 0.0 else y[L.X]
    meas[L.M_X] = _sense(x_beam, p[K_SXN], p[K_SXQ], 0.0, p[K_SXR], rng)
    fr = p[K_SFR]
    meas[L.M_F_LC] = _sense(alg[L.A_F_LC], p[K_SFN], p[K_SFQ], -fr, fr, rng)
    meas[L.M_SPEED] = _sense(y[L.OMEGA], 0.0, p[K_SWQ], -1e5, 1e5, rng)
    meas[L.M_TORQUE] = _sense(aux[L.T_MOTOR], 0.0, p[K_STQ], -1e4, 1e4, rng)
    meas[L.M_U_DC] = p[K_UDC]
    en = aux[L.EN]
    tm, w = aux[L.T_MOTOR], y[L.OMEGA]
    pel = tm * w
    if en > 0.5:
        pel += motor_loss(tm, w, p[K_LCU], p[K_LW], p[K_LIDLE])
    meas[L.M_I_DC] = pel / p[K_UDC]
    meas[L.M_I_LHP] = aux[L.I_LHP]
    meas[L.M_I_LHR] = aux[L.I_LHR]
    meas[L.M_DIFF_PIST] = aux[HELD0 + L.C_DIFF_PIST]
    meas[L.M_DIFF_ROD] = aux[HELD0 + L.C_DIFF_ROD]
    meas[L.M_INV_STATE] = en if aux[L.CMD_AGE] <= p[K_TIMEOUT] else 2.0
    fault = int(aux[HELD0 + L.C_FAULT])
    if fault & L.FAULT_INVERTER:
        meas[L.M_INV_STATE] = 3.0
    meas[L.M_VALVE_FAULT] = float(fault & (L.FAULT_LHP_OPEN | L.FAULT_LHR_OPEN | L.FAULT_DP_OPEN
                                           | L.FAULT_DR_OPEN))

