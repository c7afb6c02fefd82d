"""The speed lead of a force switch: when the pump speed starts to change before the Diff
valves swap, from the drive's speed-ramp time (``sync.speed_lead_offset``, ``_gain``)."""

from __future__ import annotations

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import Quadrant

#: the force switches with a Diff swap, in the order of ``sync.speed_lead_offset``/``_gain``
LEAD_SWITCHES: tuple[tuple[Quadrant, Quadrant], ...] = (
    (Quadrant.Q1, Quadrant.Q2), (Quadrant.Q2, Quadrant.Q1),
    (Quadrant.Q3, Quadrant.Q4), (Quadrant.Q4, Quadrant.Q3))


def ramp_time(v: float, p: ControllerParams) -> float:
    """How long [s] the drive needs for the speed step of a Diff swap at velocity ``v``.

    At the same rod velocity the pump serves the other chamber after the swap, so its
    speed moves between A_pist*|v|/D and A_ann*|v|/D. The drive accelerates the rotor
    (``actuator.rotor_inertia`` J) with the torque reserve above the load torque
    (``speed.torque_reserve``): J*dw/T_reserve. At high speed its shaft power bounds
    the change of the rotor's kinetic energy first: J*(w_hi^2 - w_lo^2)/(2*P), with P
    the power limit times ``speed.power_margin``. The larger of the two. At 0.05 / 0.10
    / 0.15 m/s on the reference rig: 5.9 / 12.9 / 29.0 ms.

    The request's velocity sets it, not the measured speed or pressures: those carry the
    switch's own transient, and a lead that moved with them could trigger the swap twice.
    """
    a, sp = p.actuator, p.speed
    av = v if v >= 0.0 else -v
    w_hi = a.area_piston * av / a.disp_rad
    w_lo = a.area_annulus * av / a.disp_rad
    j = a.rotor_inertia
    t_torque = j * (w_hi - w_lo) / sp.torque_reserve if sp.torque_reserve > 0.0 else 0.0
    t_power = j * (w_hi * w_hi - w_lo * w_lo) / (2.0 * a.power_limit * sp.power_margin)
    return t_torque if t_torque > t_power else t_power


#: the entry of each switch, by the quadrant it leaves (each leaves to one quadrant only)
_ENTRY = {a: k for k, (a, _) in enumerate(LEAD_SWITCHES)}


def switch_index(a: Quadrant, b: Quadrant) -> int:
    """The entry of the force switch a -> b in ``sync.speed_lead_offset``/``_gain``."""
    return _ENTRY[a]


def speed_lead_for(a: Quadrant, b: Quadrant, v: float, p: ControllerParams) -> float:
    """How long [s] before the new Diff valve is commanded open the pump speed of a force
    switch a -> b starts to change: offset + gain * :func:`ramp_time`, within 0 and the
    whole BREAK (``actuator.diff_switch_time + sync.diff_margin``: the speed changes at
    once).

    The Diff valves swap the chamber the pump serves: at the same velocity the speed must
    change by the area ratio, which the drive needs :func:`ramp_time` for. Until the swap
    the velocity the pump stands for is D*w/A_old, after it D*w/A_new: the swap should
    fall inside the speed ramp so that neither error is the whole step. Where inside
    differs per switch (with the load rig's force control, docs/control.md), so the line
    offset + gain * T_ramp is fitted per switch on the tuning set by ``python -m hil
    tune-leads``. Through the ramp time it follows the drive: another rotor inertia,
    torque reserve, power limit, displacement or cylinder moves the lead with it.
    """
    sy = p.sync
    k = switch_index(a, b)
    lead = sy.speed_lead_offset[k] + sy.speed_lead_gain[k] * ramp_time(v, p)
    hi = p.actuator.diff_switch_time + sy.diff_margin
    return hi if lead > hi else (lead if lead > 0.0 else 0.0)


_EARLY_CACHE: dict[tuple[str, ...], frozenset[tuple[Quadrant, Quadrant]]] = {}


def early_switches(p: ControllerParams) -> frozenset[tuple[Quadrant, Quadrant]]:
    """The force switches whose speed changes at once (``sync.speed_early``), as pairs."""
    key = p.sync.speed_early
    got = _EARLY_CACHE.get(key)
    if got is None:
        got = frozenset((Quadrant(int(t[1])), Quadrant(int(t[4]))) for t in key)
        _EARLY_CACHE[key] = got
    return got
