"""Open-loop command profiles that sequence the valves per quadrant (no controller).

In Q1/Q4 the rod-side differential valve is open and the pump delivers the piston flow,
n = A_pist*v/D; in Q2/Q3 the piston-side one is open and n = A_ann*v/D (docs/physics.md).
Both load-holding valves are open while the rod moves. The laminar leakage of the pump at
the expected pressure difference is added in pump mode (Q1, Q3) and taken off in motor mode
(Q2, Q4), the way the controller corrects for volumetric efficiency. There is no position
feedback and no active throttling: the profiles give steady motion for the efficiency map
and a feed-forward baseline for load cycles.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np

from firmware_model import slots as L
from hil.plant import InitialConditions
from hil.plant.params import RigParams
from hil.plant.scenarios import reversal_profile

__all__ = ["QUADRANTS", "REFERENCE_VALVING", "SteadyPoint", "Valving", "quadrant_of",
           "steady_point", "feedforward_commands"]

QUADRANTS = ("Q1", "Q2", "Q3", "Q4")


@dataclass(frozen=True)
class Valving:
    """Valve currents and timing of the open-loop profiles."""

    open_current: float  # [A] LH valves held open
    peak_current: float  # [A] for the first peak_time after opening
    peak_time: float  # [s]
    settle_time: float  # [s] valves open before the pump starts
    ramp_time: float  # [s] pump speed ramp up and down


#: the load-holding valve currents and peak time of the plant's open-loop scenarios
#: (:func:`hil.plant.scenarios.reversal_profile`), one source for both kinds of profile
_SCENARIO_VALVES = {k: p.default for k, p in inspect.signature(reversal_profile).parameters.items()
                    if k in ("open_current", "peak_current", "peak_time")}

REFERENCE_VALVING = Valving(**_SCENARIO_VALVES, settle_time=0.15, ramp_time=0.15)


def quadrant_of(v: float, force: float) -> str:
    """Quadrant of a motion [m/s] under a load force [N] (+ = pulling the rod out)."""
    if v > 0:
        return "Q1" if force <= 0 else "Q2"
    return "Q3" if force >= 0 else "Q4"


def _speed(rig: RigParams, quadrant: str, v: float, force: float) -> float:
    """Motor speed request [rad/s] for rod velocity v [m/s] in ``quadrant``."""
    c, pump = rig.cylinder, rig.pump
    area = c.area_piston if quadrant in ("Q1", "Q4") else c.area_annulus
    dp = abs(force) / area
    leak = pump.leakage * dp
    q = area * abs(v) + (leak if quadrant in ("Q1", "Q3") else -leak)
    return math.copysign(max(q, 0.0) / pump.displacement * 2.0 * math.pi, v)


def _enabled_commands(rig: RigParams, n: int, force: float | np.ndarray) -> np.ndarray:
    """(n, NC) commands: inverter enabled at its peak torque, both command streams valid,
    the rig's force set-point ``force`` [N], valves closed and the pump at rest."""
    cmds = np.zeros((n, L.NC))
    cmds[:, L.C_ENABLE] = 1.0
    cmds[:, L.C_TORQUE_LIMIT] = rig.inverter.peak_torque
    cmds[:, L.C_VALID] = 1.0
    cmds[:, L.C_VALID_VALVES] = 1.0
    cmds[:, L.C_FORCE] = force
    return cmds


@dataclass(frozen=True)
class SteadyPoint:
    """Commands of one efficiency-map point and where to evaluate them."""

    quadrant: str
    velocity: float  # [m/s] requested
    force: float  # [N] rig force set-point
    cmds: np.ndarray  # (n, NC)
    v_profile: np.ndarray  # (n,) rod velocity the profile asks for [m/s]
    initial: InitialConditions
    window: tuple[int, int]  # rows [start, stop) of the evaluation window


def steady_point(rig: RigParams, quadrant: str, speed: float, force: float, *,
                 window: float, margin: float, valving: Valving,
                 p_acc0: float, period: float) -> SteadyPoint:
    """Load, accelerate, run and stop at |v| = ``speed`` [m/s] under |F| = ``force`` [N].

    The signs follow the quadrant: Q1 extend + pushing, Q2 extend + pulling, Q3 retract +
    pulling, Q4 retract + pushing. The rod starts ``margin`` [m] from the end stop it moves
    away from and stops ``margin`` before the other. The evaluation window is the
    ``window`` [s] before the deceleration starts (paper 002 §4.2: 400 ms).
    """
    if quadrant not in QUADRANTS:
        raise ValueError(f"quadrant: expected one of {QUADRANTS}, but got {quadrant!r}")
    if speed <= 0 or force < 0:
        raise ValueError(f"expected speed > 0 and force >= 0 (magnitudes), but got "
                         f"{speed}, {force}")
    c = rig.cylinder
    sign = 1.0 if quadrant in ("Q1", "Q2") else -1.0
    fsign = -1.0 if quadrant in ("Q1", "Q4") else 1.0
    v, f = sign * speed, fsign * force
    travel = c.stroke - 2.0 * margin
    t_acc = valving.ramp_time
    t_move = travel / speed - t_acc  # ramp up and down each lose half their time's travel
    if t_move < window + 0.1:
        raise ValueError(f"speed [m/s]: expected a stroke long enough for the {window} s "
                         f"window, but {speed} m/s uses it up in {travel / speed:.2f} s")
    t_open = 0.2
    t_run = t_open + valving.settle_time
    t_dec = t_run + t_acc + t_move
    t_stop = t_dec + t_acc
    t_end = t_stop + 0.3
    n = int(round(t_end / period))
    t = period * np.arange(n)
    cmds = _enabled_commands(rig, n, f)
    op = (t >= t_open) & (t < t_stop + 0.1)
    cmds[op, L.C_I_LHP] = valving.open_current
    cmds[op, L.C_I_LHR] = valving.open_current
    pk = (t >= t_open) & (t < t_open + valving.peak_time)
    cmds[pk, L.C_I_LHP] = valving.peak_current
    cmds[pk, L.C_I_LHR] = valving.peak_current
    diff = L.C_DIFF_ROD if quadrant in ("Q1", "Q4") else L.C_DIFF_PIST
    cmds[op, diff] = 1.0
    w = _speed(rig, quadrant, v, f)
    prof = np.clip((t - t_run) / t_acc, 0.0, 1.0) - np.clip((t - t_dec) / t_acc, 0.0, 1.0)
    cmds[:, L.C_SPEED] = w * prof
    x0 = margin if sign > 0 else c.stroke - margin
    i1 = int(round(t_dec / period))
    i0 = i1 - int(round(window / period))
    return SteadyPoint(quadrant, v, f, cmds, v * prof,
                       InitialConditions(x0=x0, force0=f, p_acc0=p_acc0), (i0, i1))


def feedforward_commands(rig: RigParams, v: np.ndarray, force: np.ndarray, *,
                         valving: Valving, moving_velocity: float,
                         hysteresis: tuple[float, float]) -> np.ndarray:
    """Open-loop commands (n, NC) that follow a velocity and force profile sample by sample.

    The quadrant comes from the sign of v and the load pressure -F/A_pist with the active
    hysteresis band ``hysteresis`` = (switch, return) [Pa] for extension (Q1 -> Q2 below the
    first, back above the second), mirrored for retraction. Below ``moving_velocity``
    [m/s] the load-holding valves are closed and the pump stands still.
    """
    n = v.shape[0]
    cmds = _enabled_commands(rig, n, force)
    lo, hi = hysteresis
    pl = -force / rig.cylinder.area_piston
    q = "Q1"
    opened = -1.0
    for i in range(n):
        if abs(v[i]) < moving_velocity:
            opened = -1.0
            continue
        if v[i] > 0:
            q = ("Q2" if pl[i] < lo else "Q1") if q not in ("Q1", "Q2") else (
                "Q2" if (q == "Q1" and pl[i] < lo) or (q == "Q2" and pl[i] <= hi) else "Q1")
        else:
            q = ("Q4" if pl[i] > -lo else "Q3") if q not in ("Q3", "Q4") else (
                "Q4" if (q == "Q3" and pl[i] > -lo) or (q == "Q4" and pl[i] >= -hi) else "Q3")
        if opened < 0:
            opened = i * 1.0
        cur = valving.peak_current if (i - opened) * 1e-3 < valving.peak_time else \
            valving.open_current
        cmds[i, L.C_I_LHP] = cur
        cmds[i, L.C_I_LHR] = cur
        cmds[i, L.C_DIFF_ROD if q in ("Q1", "Q4") else L.C_DIFF_PIST] = 1.0
        cmds[i, L.C_SPEED] = _speed(rig, q, float(v[i]), float(force[i]))
    return cmds
