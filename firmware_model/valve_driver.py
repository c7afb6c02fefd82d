"""Valve-driver firmware and the valves it drives.

Proportional load-holding valves: a current-controlled coil (first order) and
a spool that follows the current's opening target with a first-order lag. A
current above ``current_full`` (the peak phase) sets a target beyond full
opening, so the spool reaches full opening faster, as a peak-and-hold driver
does. On/off differential valves switch with a linear stroke in
``switch_time``.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def lh_spool(
    i_set: float,
    i_now: float,
    s_now: float,
    decay_coil: float,
    decay_spool: float,
    i_crack: float,
    i_full: float,
    i_max: float,
) -> tuple[float, float]:
    """(coil current [A], opening [0, 1]) one update later at set-point i_set.

    ``decay_coil`` and ``decay_spool`` are exp(-h/tau) of the coil and the spool over
    the update interval h (constant for a fixed rate, so the caller computes them once).
    """
    i_set = min(max(i_set, 0.0), i_max)
    i_new = i_set + (i_now - i_set) * decay_coil
    i_mid = 0.5 * (i_now + i_new)
    target = (i_mid - i_crack) / (i_full - i_crack)
    s_new = target + (s_now - target) * decay_spool
    return i_new, min(1.0, max(0.0, s_new))


@njit(cache=True)
def switching_valve(cmd: float, s_now: float, h: float, switch_time: float) -> float:
    """Opening [0, 1] of an on/off valve after h seconds: linear stroke toward cmd."""
    target = 1.0 if cmd > 0.5 else 0.0
    step = h / switch_time
    if target > s_now:
        return min(target, s_now + step)
    return max(target, s_now - step)
