"""PMSM inverter firmware: speed PI with torque, speed and power limits.

The speed loop runs at the plant's substep rate (a digital drive at several
kHz). Its gains set the ~50 ms speed settling of the reference drive.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def inverter_torque(
    integ: float,
    w_ref: float,
    w: float,
    enabled: bool,
    torque_limit: float,
    kp: float,
    ki: float,
    peak_torque: float,
    power_limit: float,
    max_speed: float,
    h: float,
) -> tuple[float, float]:
    """(torque reference [N*m], new integrator state [N*m]) of the speed loop.

    Limits: |T| <= min(peak_torque, torque_limit, power_limit/|w|); speed
    request clamped to +-max_speed. Anti-windup by conditional integration.
    Disabled: zero torque and a reset integrator (the motor coasts).
    """
    if not enabled:
        return 0.0, 0.0
    if w_ref > max_speed:
        w_ref = max_speed
    elif w_ref < -max_speed:
        w_ref = -max_speed
    t_max = min(peak_torque, max(torque_limit, 0.0))
    aw = abs(w)
    if aw * t_max > power_limit:
        t_max = power_limit / aw
    e = w_ref - w
    t = kp * e + integ
    sat = False
    if t > t_max:
        t = t_max
        sat = e > 0.0
    elif t < -t_max:
        t = -t_max
        sat = e < 0.0
    if not sat:
        integ += ki * e * h
        integ = min(t_max, max(-t_max, integ))
    return t, integ
