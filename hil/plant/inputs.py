"""The period's input table: what the device firmware hands the right-hand side.

The drive firmware and the rig's force controller run once a device slot (NSLOT slots
a control period). Each slot writes its outputs into the input vector ``ub``, a table over
the whole period: the four valve openings [-] at every slot boundary (linear within a
slot), the motor torque [N*m] and the rig servovalve command [-] of every slot (held over
the slot), and per period the inverter enable, the prescribed motor speed [rad/s] and
load-cell force [N] at the period's start and end (linear in between), the injected leak's
conductance [m^3/(s*Pa)] and the prescribed speed's slope [rad/s^2].

The right-hand side reads the table at a fraction ``th`` of the period: the slot is the
one whose interval (j/NSLOT, (j+1)/NSLOT] holds ``th`` (left-continuous, so a step that
ends on a slot boundary still sees the slot it covers). The other modules import this
one as ``U`` and index ``ub[U.TM0 + j]``, as they index the slot layout ``L``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

NSMAX = 64  # the most device slots a period may have (the parameter file's bound)
NVALVE = 4  # valve openings: LH_pist, LH_rod, Diff_pist, Diff_rod
NSLOTS = 0  # the number of slots in the table
OPEN0 = 1  # openings: OPEN0 + q*(NSMAX+1) + j is valve q at the start of slot j
TM0 = OPEN0 + NVALVE * (NSMAX + 1)  # motor torque of slot j [N*m]
USV0 = TM0 + NSMAX  # rig servovalve command of slot j [-]
EN = USV0 + NSMAX  # inverter enabled (0/1)
W0 = EN + 1  # replay: prescribed motor speed at the period's start [rad/s]
W1 = EN + 2  # ... and at its end
F0 = EN + 3  # replay, drives: prescribed load-cell force at the period's start [N]
F1 = EN + 4  # ... and at its end
LPLEAK = EN + 5  # injected external leak of the low-pressure circuit [m^3/(s*Pa)]
DW = EN + 6  # replay: slope of the prescribed speed over the period [rad/s^2]
NU = EN + 7
#: the valves' rows in the table, in the order of :data:`NVALVE`
LHP, LHR, DP, DR = (OPEN0 + q * (NSMAX + 1) for q in range(NVALVE))


@njit(cache=True, inline="always", error_model="numpy")
def lerp(a: float, b: float, t: float) -> float:
    """a + (b - a) * t: the value a fraction t of the way from a to b."""
    return a + (b - a) * t


@njit(cache=True, inline="always", error_model="numpy")
def slot_at(ub: np.ndarray, th: float) -> tuple[int, float]:
    """(slot j, fraction of the slot) at the fraction ``th`` of the period (left-continuous)."""
    ns = ub[NSLOTS]
    u = th * ns
    j = int(np.ceil(u)) - 1
    if j < 0:
        j = 0
    elif j > ns - 1:
        j = int(ns) - 1
    return j, u - j


@njit(cache=True, inline="always", error_model="numpy")
def opening(ub: np.ndarray, row: int, j: int, frac: float) -> float:
    """Opening [-] of the valve in table row ``row`` a fraction ``frac`` into slot j."""
    return lerp(ub[row + j], ub[row + j + 1], frac)
