"""Quasi-stationary efficiency map per quadrant (paper 002 §4.2, Fig. 4.3).

Each point: the rig applies a constant force, the rod is accelerated to a constant velocity,
runs and stops. ``driver="open"`` sequences the valves per quadrant by hand
(:mod:`hil.cycles.openloop`); ``driver="closed"`` asks the controller for the same velocity
profile (velocity mode), so its quadrant choice, active throttling near the boundaries and
volumetric-efficiency correction take part. The quadrant of a point is where it lies in
the v-F plane, whatever mode the controller chose. The window before the deceleration
(400 ms in the paper) is evaluated with Eq. 4.2: the net energy of each boundary (rod F*v,
DC side U*I, accumulator p*Q) over the window; the ones with a positive net are inputs, the
negative ones outputs, eta = E_out / E_in.

The accumulator flow is the simulated true flow (``eta``) and also the paper's estimate
(A_pist - A_ann)*v (``eta_estimate``). A point whose mean load-cell force misses the
set-point by more than ``force_tolerance`` (the HiL rig's servovalve runs out of flow at
high velocity) or whose velocity is below half the request (power limit) is marked invalid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.cycles.energy import quasi_stationary_efficiency, trace_energies
from hil.cycles.openloop import QUADRANTS, REFERENCE_VALVING, Valving, steady_point
from hil.plant.params import RigParams, load_rig

__all__ = ["DRIVERS", "MapSettings", "REFERENCE_MAP", "map_cases", "run_point", "peak_efficiency",
           "REFERENCE_SPEEDS", "REFERENCE_FORCES"]


@dataclass(frozen=True)
class MapSettings:
    window: float  # [s] evaluated before the deceleration
    margin: float  # [m] from each end stop
    valving: Valving
    p_acc0: float  # [Pa abs] accumulator pressure at the start
    period: float  # [s] control period
    force_tolerance: float  # [-] relative force error beyond which a point is invalid


REFERENCE_MAP = MapSettings(window=0.4, margin=0.02, valving=REFERENCE_VALVING, p_acc0=3.0e5,
                            period=1e-3, force_tolerance=0.05)
REFERENCE_SPEEDS = (0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2)  # [m/s]
REFERENCE_FORCES = (2.5e3, 5e3, 10e3, 20e3, 30e3, 40e3)  # [N]


DRIVERS = ("open", "closed")


def map_cases(*, speeds: Sequence[float], forces: Sequence[float],
              quadrants: Sequence[str], driver: str, rig: RigParams | None = None,
              settings: MapSettings = REFERENCE_MAP,
              controller_params: Any = None) -> list[dict[str, Any]]:
    """One case per (quadrant, |v| [m/s], |F| [N]); the rig is the reference rig if None.

    ``controller_params`` (``eha_ctrl.params.ControllerParams``, closed driver only) is
    loaded here once when None, so that every case of a sweep runs the same controller.
    """
    r = rig if rig is not None else load_rig()
    if driver not in DRIVERS:
        raise ValueError(f"driver: expected one of {DRIVERS}, but got {driver!r}")
    for q in quadrants:
        if q not in QUADRANTS:
            raise ValueError(f"quadrant: expected one of {QUADRANTS}, but got {q!r}")
    ctl = controller_params
    if driver == "closed" and ctl is None:
        from eha_ctrl.params import load_params

        ctl = load_params()
    return [{"quadrant": q, "speed": float(s), "force": float(f), "rig": r,
             "settings": settings, "driver": driver, "controller": ctl}
            for q in quadrants for s in speeds for f in forces]


def _closed(rig: RigParams, pt: Any, period: float, ctl: Any) -> Any:
    """Run the controller on the point's velocity profile; a Trace-like result."""
    from types import SimpleNamespace

    from hil.harness import closed_loop
    from hil.plant import L

    v = pt.v_profile
    n = v.shape[0]

    def vp(t: float) -> float:
        return float(v[min(int(round(t / period)), n - 1)])

    res = closed_loop.run(vp, lambda t: pt.force, n * period, x0=pt.initial.x0,
                          p_acc0=pt.initial.p_acc0, params=ctl, rig=rig, seed=0)
    if res.error:
        raise RuntimeError(f"closed loop at {pt.quadrant} {pt.velocity} m/s {pt.force} N: "
                           f"expected the run to finish, but got {res.error}")
    y = np.zeros((len(res.t), L.NY))
    y[:, L.V] = res.v
    return SimpleNamespace(t=res.t, y=y, v=res.v, alg=res.alg, meas=res.meas)


def run_point(case: dict[str, Any]) -> dict[str, Any]:
    """Simulate one map point; returns its measured velocity, force, powers, efficiencies."""
    from hil.plant import L, Plant

    rig: RigParams = case["rig"]
    st: MapSettings = case["settings"]
    pt = steady_point(rig, case["quadrant"], case["speed"], case["force"], window=st.window,
                      margin=st.margin, valving=st.valving, p_acc0=st.p_acc0,
                      period=st.period)
    if case["driver"] == "closed":
        tr = _closed(rig, pt, st.period, case["controller"])
    else:
        tr = Plant(rig, period=st.period, initial=pt.initial).run(pt.cmds)
    i0, i1 = pt.window
    out: dict[str, Any] = {"quadrant": case["quadrant"], "speed_req": case["speed"],
                           "force_req": pt.force, "driver": case["driver"]}
    for flow in ("true", "estimate"):
        ce = trace_energies(tr, rig, accumulator_flow=flow, stored_change=0.0, start=i0,
                            stop=i1)
        nets = {"mech": ce.cyl_in + ce.cyl_out, "elec": ce.elec_net, "acc": ce.acc_net}
        out["eta" if flow == "true" else "eta_estimate"] = quasi_stationary_efficiency(nets)
        if flow == "true":
            span = float(tr.t[i1 - 1] - tr.t[i0]) + st.period
            out.update(p_mech=nets["mech"] / span, p_elec=nets["elec"] / span,
                       p_acc=nets["acc"] / span)
    v = float(tr.v[i0:i1].mean())
    f = float(tr.alg[i0:i1, L.A_F_LC].mean())
    c = rig.cylinder
    if i1 > len(tr.t):
        raise RuntimeError(f"point {pt.quadrant} {pt.velocity} m/s: expected {i1} periods, "
                           f"but the run has {len(tr.t)}")
    p_load = tr.alg[i0:i1, L.A_P_PIST] - c.alpha * tr.alg[i0:i1, L.A_P_ROD]
    out.update(v=v, force=f, p_cyl=float(np.mean(np.abs(p_load * c.area_piston
                                                          * tr.v[i0:i1]))))
    ferr = abs(f - pt.force) / max(abs(pt.force), 1.0)
    out["valid"] = bool(ferr <= st.force_tolerance and abs(v) >= 0.5 * case["speed"]
                        and math.isfinite(out["eta"]))
    out["eta"] = float(out["eta"])
    out["eta_estimate"] = float(out["eta_estimate"])
    return out


def peak_efficiency(results: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Highest valid efficiency per quadrant [%] (nan where no point is valid)."""
    best: dict[str, float] = {}
    for q in QUADRANTS:
        vals = [r["eta"] for r in results if r["quadrant"] == q and r["valid"]]
        best[q] = round(100.0 * max(vals), 1) if vals else math.nan
    return best
