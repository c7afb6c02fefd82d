"""The substep input vector: what the devices hand the right-hand side for one slot.

``ub`` holds the four valve openings [-] at the start (``*0``) and end (``*1``) of the
interval, the motor torque [N*m], the rig servovalve command [-], the inverter enable,
the prescribed motor speed [rad/s] and load-cell force [N] at both ends, the injected
leak's conductance [m^3/(s*Pa)] and the prescribed speed's slope [rad/s^2]. Within the
interval the right-hand side interpolates the ``*0``/``*1`` pairs linearly. The other
modules import this one as ``U`` and index ``ub[U.LHP0]``, as they index the slot
layout ``L``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# valve openings at the start (0) and end (1) of the substep, then the held inputs
(LHP0, LHP1, LHR0, LHR1, DP0, DP1, DR0, DR1, TM, USV, EN,
 W0, W1, F0, F1, LPLEAK, DW) = range(17)
NU = 17  # DW: replay, slope of the prescribed speed over the slot [rad/s^2]
NVALVE = 4  # valve openings, each a (start, end) pair at the head of the vector


@njit(cache=True, inline="always")
def lerp(a: float, b: float, t: float) -> float:
    """a + (b - a) * t: the value a fraction t of the way from a to b."""
    return a + (b - a) * t


@njit(cache=True, inline="always")
def openings_between(ub: np.ndarray, a: float, b: float, out: np.ndarray) -> None:
    """The valve openings of ``ub`` over the part [a, b] of its interval, into ``out``."""
    for q in range(NVALVE):
        s0 = ub[2 * q]
        s1 = ub[2 * q + 1]
        out[2 * q] = lerp(s0, s1, a)
        out[2 * q + 1] = lerp(s0, s1, b)
