"""The speed lead of a force switch: when the pump speed starts to change before the Diff
valves swap (a table over the velocity per switch, ``sync.speed_lead_*``)."""

from __future__ import annotations

from eha_ctrl.params import ControllerParams
from eha_ctrl.types import Q_Q1, Q_Q2, Q_Q3, Quadrant


def speed_lead_for(a: Quadrant, b: Quadrant, v: float, p: ControllerParams) -> float:
    """How long [s] before the new Diff valve is commanded open the pump speed of a force
    switch a -> b starts to change (at most the whole BREAK: the speed changes at once).

    The Diff valves swap the chamber the pump serves: at the same velocity the speed must
    change by the area ratio 1/alpha, which the drive (rotor inertia, 6 kW) needs tens of
    ms for (J*|w1^2 - w0^2|/(2*P), ~28 ms at 0.15 m/s). Until the swap the velocity the
    pump stands for is D*w/A_old, after it D*w/A_new: the swap should fall inside the speed
    ramp so that neither error is the whole step. The ramp grows with the velocity; the
    lead is a table over |v| (``lead_velocities``, linear in between, constant beyond)
    per switch (``speed_lead_q1_q2`` ...), measured on the reference rig with its
    force-controlled load.
    """
    sy = p.sync
    if a == Q_Q1:
        tab = sy.speed_lead_q1_q2
    elif a == Q_Q2:
        tab = sy.speed_lead_q2_q1
    elif a == Q_Q3:
        tab = sy.speed_lead_q3_q4
    else:
        tab = sy.speed_lead_q4_q3
    vs = sy.lead_velocities
    av = v if v >= 0.0 else -v
    if av <= vs[0]:
        lead = tab[0]
    elif av >= vs[2]:
        lead = tab[2]
    else:
        k = 0 if av < vs[1] else 1
        lead = tab[k] + (av - vs[k]) / (vs[k + 1] - vs[k]) * (tab[k + 1] - tab[k])
    hi = p.actuator.diff_switch_time + sy.diff_margin
    return hi if lead > hi else lead


_EARLY_CACHE: dict[tuple[str, ...], frozenset[tuple[Quadrant, Quadrant]]] = {}


def early_switches(p: ControllerParams) -> frozenset[tuple[Quadrant, Quadrant]]:
    """The force switches whose speed changes at once (``sync.speed_early``), as pairs."""
    key = p.sync.speed_early
    got = _EARLY_CACHE.get(key)
    if got is None:
        got = frozenset((Quadrant(int(t[1])), Quadrant(int(t[4]))) for t in key)
        _EARLY_CACHE[key] = got
    return got
