"""Open-loop command profiles for the plant (no controller): benches, tests, examples.

The profiles sequence the valves by hand the way the controller would in steady
quadrants, so they exercise the plant through every quadrant, valve switching
and load reversal without depending on the controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_model import slots as L
from hil.plant import InitialConditions
from hil.plant.params import RigParams

__all__ = ["Stroke", "reversal_profile"]


@dataclass(frozen=True)
class Stroke:
    """One stroke at constant requested velocity with a load reversal half-way."""

    velocity: float  # [m/s], + = extend
    distance: float  # [m]
    force: float  # [N] magnitude; resistive first, then assistive after the reversal
    reversal_time: float = 0.8  # [s] force ramp duration
    rest: float = 0.4  # [s] at standstill after the stroke, valves closed


def reversal_profile(
    rig: RigParams,
    strokes: tuple[Stroke, ...],
    *,
    duration: float,
    period: float = 1e-3,
    x0: float = 0.03,
    p_acc0: float = 3.0e5,
    open_current: float = 1.25,
    peak_current: float = 1.5,
    peak_time: float = 0.06,
) -> tuple[np.ndarray, InitialConditions]:
    """(commands (n, NC), initial conditions) for a sequence of strokes with load reversals.

    Extending strokes start resistive (pushing load, Q1) and end assistive
    (pulling, Q2); retracting strokes start resistive (pulling, Q3) and end
    assistive (pushing, Q4). At the load zero crossing the differential valve
    of the new low-pressure side opens and the pump speed is rescaled to the
    area of the new high-pressure chamber.
    """
    c = rig.cylinder
    disp = rig.pump.displacement
    n = int(round(duration / period))
    t = period * np.arange(1, n + 1)
    cmds = np.zeros((n, L.NC))
    cmds[:, L.C_ENABLE] = 1.0
    cmds[:, L.C_TORQUE_LIMIT] = rig.inverter.peak_torque
    cmds[:, L.C_VALID] = 1.0
    cmds[:, L.C_VALID_VALVES] = 1.0
    first = strokes[0]
    f_start = -math.copysign(first.force, first.velocity)
    cmds[:, L.C_FORCE] = f_start
    t0 = 0.3
    for s in strokes:
        sign = 1.0 if s.velocity > 0 else -1.0
        t_move = s.distance / abs(s.velocity)
        f_res = -sign * s.force  # resistive: pushing while extending, pulling while retracting
        t_rev = t0 + 0.2 + 0.5 * t_move
        t_end = t0 + 0.2 + t_move
        t_stop = t_end + s.rest
        mv = (t >= t0) & (t < t_end)
        # valves: LH open with a peak, Diff on the low-pressure side
        cmds[mv, L.C_I_LHP] = open_current
        cmds[mv, L.C_I_LHR] = open_current
        pk = (t >= t0) & (t < t0 + peak_time)
        cmds[pk, L.C_I_LHP] = peak_current
        cmds[pk, L.C_I_LHR] = peak_current
        # force: resistive, ramp through zero at t_rev, assistive
        a = np.clip((t - (t_rev - 0.5 * s.reversal_time)) / s.reversal_time, 0.0, 1.0)
        seg = (t >= t0) & (t < t_stop)
        cmds[seg, L.C_FORCE] = f_res * (1.0 - 2.0 * a[seg])
        cmds[t >= t_stop, L.C_FORCE] = -f_res
        before = mv & (t < t_rev)
        after = mv & (t >= t_rev)
        # first part resistive: extending -> piston high (Diff_rod), retracting -> rod high
        if sign > 0:
            cmds[before, L.C_DIFF_ROD] = 1.0
            cmds[after, L.C_DIFF_PIST] = 1.0
            area_before, area_after = c.area_piston, c.area_annulus
        else:
            cmds[before, L.C_DIFF_PIST] = 1.0
            cmds[after, L.C_DIFF_ROD] = 1.0
            area_before, area_after = c.area_annulus, c.area_piston
        run = (t >= t0 + 0.2) & (t < t_end)
        w_before = s.velocity * area_before / disp * 2.0 * math.pi
        w_after = s.velocity * area_after / disp * 2.0 * math.pi
        cmds[run & (t < t_rev), L.C_SPEED] = w_before
        cmds[run & (t >= t_rev), L.C_SPEED] = w_after
        t0 = t_stop
        if t0 >= duration:
            break
    return cmds, InitialConditions(x0=x0, force0=f_start, p_acc0=p_acc0)


def bench_profile(rig: RigParams, duration: float = 20.0) -> tuple[np.ndarray, InitialConditions]:
    """The 20 s open-loop bench scenario: extend/retract at 50-150 mm/s under up to +-30 kN,
    a load reversal in every stroke (Q1->Q2 extending, Q3->Q4 retracting)."""
    strokes = (
        Stroke(0.10, 0.25, 30e3),
        Stroke(-0.10, 0.25, 30e3),
        Stroke(0.15, 0.25, 15e3),
        Stroke(-0.15, 0.25, 15e3),
        Stroke(0.05, 0.12, 30e3),
        Stroke(-0.12, 0.12, 20e3),
        Stroke(0.12, 0.2, 25e3),
        Stroke(-0.12, 0.2, 25e3),
    )
    return reversal_profile(rig, strokes, duration=duration)
