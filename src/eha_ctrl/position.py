"""Outer position loop: v_req = v_ff + PI(x_ref - x), clamped, with anti-windup.

Without a position reference (x_ref NaN) the velocity feed-forward passes through and the
integrator is cleared.

>>> from eha_ctrl.params import load_params
>>> P = load_params()
>>> s, v, _ = step(PositionState(), PositionInputs(0.05, 0.11, 0.10), P, 1e-3)
>>> round(v, 4)        # 0.05 + 8*0.01 + 4*0.01*1e-3
0.13
"""

from __future__ import annotations

import math
from typing import NamedTuple

from eha_ctrl.params import ControllerParams


class PositionState(NamedTuple):
    integ: float = 0.0  # [m/s]


class PositionInputs(NamedTuple):
    v_ff: float  # [m/s]
    x_ref: float  # [m], NaN = velocity mode
    x: float  # [m]


def step(
    state: PositionState, inp: PositionInputs, params: ControllerParams, dt: float
) -> tuple[PositionState, float, tuple[()]]:
    """One period: (state, velocity request [m/s], no events)."""
    pp = params.position
    lo, hi = -pp.v_max_retract, pp.v_max_extend
    if not math.isfinite(inp.x_ref):
        return (state if state.integ == 0.0 else PositionState(0.0)), \
            min(hi, max(lo, inp.v_ff)), ()
    e = inp.x_ref - inp.x
    integ = state.integ + pp.ki * e * dt
    v = inp.v_ff + pp.kp * e + integ
    if v > hi or v < lo:  # conditional integration: keep the old integrator
        integ = state.integ
        v = min(hi, max(lo, inp.v_ff + pp.kp * e + integ))
    return PositionState(integ), v, ()
