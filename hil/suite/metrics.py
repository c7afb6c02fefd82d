"""Metrics of one closed-loop case and the pass/fail verdict against the suite criteria.

Velocity is the true rod velocity of the simulated rig [m/s] (reported in mm/s); the
deviation is taken from the case's request. Pressures are the true absolute pressures.
Energies are the EHA's at its boundaries and its own losses; the load rig's supply and
losses are reported apart from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from eha_ctrl.boundaries import v_max_power
from eha_ctrl.types import Q_Q1, Q_Q4, Phase
from firmware_model import slots as L
from hil.cycles.energy import eha_loss, rig_loss
from hil.harness.closed_loop import Result, actuator_from_rig
from hil.plant.params import RigParams, load_rig
from hil.suite.cases import Case

#: a run the rig's drive cannot power must deliver at least the velocity the rig's
#: parameters allow at this share of the drive's power [-] (the controller keeps a power
#: margin of its own)
FEASIBLE_POWER_SHARE = 0.9


def sequence_of(live: np.ndarray) -> list[str]:
    """Live quadrants in order, standstill (NONE) left out, repeats collapsed."""
    seq: list[str] = []
    for q in live.astype(int):
        if q == 0:
            continue
        name = f"Q{q}"
        if not seq or seq[-1] != name:
            seq.append(name)
    return seq


def _longest(mask: np.ndarray, dt: float) -> float:
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best * dt


def _f(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 4)


@dataclass(frozen=True)
class _Windows:
    """The time axis of one run and its evaluation windows (boolean masks)."""

    t: np.ndarray  # [s]
    dt: float  # [s]
    transition: np.ndarray  # the case's window and the settling time after it
    after: np.ndarray  # from the window's end to the end of the hold
    late: np.ndarray  # from the window's end plus the settling time to the end of the hold


def _windows(case: Case, res: Result) -> _Windows:
    tm, t = case.timing, res.t
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    t0, t1 = case.window
    he = case.hold_end
    return _Windows(t, dt, (t >= t0) & (t <= t1 + tm.settle), (t >= t1) & (t <= he),
                    (t >= t1 + tm.settle) & (t <= he))


def _tracking(case: Case, res: Result, w: _Windows) -> dict[str, float]:
    """Velocity deviation from the request: peak and rms in the transition, the largest
    late one, the settling time [s] and the longest rest inside the transition [s]."""
    tm, t, dt = case.timing, w.t, w.dt
    t0, t1 = case.window
    he = case.hold_end
    dev = res.v - res.v_case
    win, after, late = w.transition, w.after, w.late
    peak = float(np.max(np.abs(dev[win]))) if win.any() else math.nan
    rms = float(np.sqrt(np.mean(dev[win] ** 2))) if win.any() else math.nan
    late_dev = float(np.max(np.abs(dev[late]))) if late.any() else math.nan
    bad = np.abs(dev) >= tm.tolerance
    idx = np.nonzero(bad & after)[0]
    if not after.any():
        settling = math.nan
    elif len(idx) == 0:
        settling = 0.0
    else:
        last = t[idx[-1]]
        settling = math.inf if last >= he - dt else float(last - t1 + dt)
    # rest: longest stay with |v| small inside the transition
    rest_s = _longest(np.abs(res.v[(t >= t0) & (t <= t1 + tm.settle)]) < tm.rest_speed, dt)
    return {"peak": peak, "rms": rms, "late": late_dev, "settling": settling, "rest": rest_s}


def _power_limit(res: Result, w: _Windows) -> tuple[bool, float, float]:
    """(limited, late deviation from the limited request [m/s], shortfall [m/s]).

    A request beyond the drive's 6 kW cannot be met (paper 002, Fig. 4.1): such a run is
    judged against the velocity the controller limited it to, and the shortfall reported.
    """
    after, late = w.after, w.late
    v_cmd = res.status_of("v_req")
    limited = bool(np.any(np.abs(v_cmd[after]) < np.abs(res.v_case[after]) - 1e-3))
    dev_feasible = res.v - v_cmd
    late_feasible = (float(np.max(np.abs(dev_feasible[late]))) if late.any() else math.nan)
    shortfall = (float(np.max(np.abs(res.v_case[late]) - np.abs(v_cmd[late])))
                 if limited and late.any() else 0.0)
    return limited, late_feasible, shortfall


def _feasible(res: Result, w: _Windows, rig: RigParams | None
              ) -> tuple[bool, float, float, bool]:
    """(the request exceeds what the rig can deliver, the feasible |v| [m/s], the share of
    it delivered [%], at least the velocity at ``FEASIBLE_POWER_SHARE`` of the power
    delivered (judged only beyond the drive, else False)), over the late window, from the
    rig's parameters and pressures alone.

    The feasible velocity is the drive's full shaft power (its power, torque and speed
    limits, the pump's friction torques) at the pump pressure difference the rig had, less
    the pump's leakage and the oil's compression, on the chamber area the pump serves in
    the live quadrant (piston side in Q1 and Q4); nothing the controller reports enters.
    """
    late = w.late
    if not late.any():
        return False, math.nan, math.nan, False
    act = actuator_from_rig(rig).actuator
    dp = res.alg[late, L.A_P_A] - res.alg[late, L.A_P_B]
    live = res.status_of("live")[late]
    v_case = res.v_case[late]
    piston = (live == int(Q_Q1)) | (live == int(Q_Q4)) | ((live == 0) & (v_case >= 0.0))
    area = np.where(piston, act.area_piston, act.area_annulus)
    speed = np.abs(v_case)

    def feasible(power: float) -> np.ndarray:
        return np.array([v_max_power(act, float(a), float(p), power, 1 if v >= 0.0 else -1)
                         for a, p, v in zip(area, dp, v_case, strict=True)])

    v_phys = feasible(1.0)
    limited = bool(np.any(speed > v_phys + 1e-3))
    target = float(np.mean(np.minimum(speed, v_phys)))
    delivered = float(np.mean(np.abs(res.v[late])))
    share = 100.0 * delivered / target if target > 0.0 else math.nan
    enough = limited and delivered >= float(np.mean(np.minimum(speed,
                                                                feasible(FEASIBLE_POWER_SHARE))))
    return limited, float(np.mean(v_phys)), share, enough


def _accumulator(res: Result, rig: RigParams, dt: float) -> tuple[bool, float, float]:
    """(the case's extension needs more oil than the accumulator held at the start, the oil
    it needs [m^3], the oil held [m^3]), from the rig's parameters and the request alone.

    Extending, the accumulator gives the differential flow (A_pist - A_rod)*v whichever
    quadrant is live, and retracting it takes it back, so the case needs that area times
    the largest extension of its request beyond its start. The accumulator held the oil
    above its precharge at the first sample's pressure, by the plant's own gas law (the
    precharge at the oil temperature, the polytropic exponent of the rig file); below its
    precharge it is empty, and the low-pressure side has nothing left to feed.
    """
    if not len(res.v_case):
        return False, math.nan, math.nan
    c = rig.cylinder
    travel = float(max(0.0, np.max(np.cumsum(res.v_case)) * dt))
    need = (c.area_piston - c.area_annulus) * travel
    p_start = float(res.alg[0, L.A_P_LP])
    if not math.isfinite(p_start):  # not recorded (a bus run's first frame missing)
        return False, need, math.nan
    held = rig.accumulator_oil(p_start)
    return need >= held, need, held


def _energies(e: dict[str, float]) -> dict[str, float | None]:
    """Boundary energies of the EHA [J] (electric input, into the accumulator, load work on
    the rod), its own losses, and apart from them the load rig's: its supply's energy and
    its losses (load-cylinder friction, servovalve); None where not measured (over a bus)."""
    def measured(x: float) -> float | None:
        return round(x, 1) if math.isfinite(x) else None

    return {
        "energy_electric_J": round(e["electric"], 1),
        "energy_accumulator_J": round(e["accumulator"], 1),
        "energy_load_J": round(e["load"], 1),
        "energy_loss_J": round(eha_loss(e), 1),
        "energy_rig_supply_J": measured(e["supply"]),
        "energy_rig_loss_J": measured(rig_loss(e)),
    }


def _checks(case: Case, res: Result, w: _Windows, tr: dict[str, float], seq: list[str],
            limited: bool, late_feasible: float) -> dict[str, bool]:
    """The suite criteria, each True if met."""
    tm, t = case.timing, w.t
    complete = not res.error and len(t) > 0 and t[-1] >= case.duration - 2 * w.dt
    ports = np.minimum(res.alg[:, L.A_P_A], res.alg[:, L.A_P_B])
    late_dev = tr["late"]
    checks = {
        "completed": complete,
        "sequence": seq == list(case.expected),
        "settled": (math.isfinite(late_dev) and late_dev < tm.tolerance) or (
            limited and math.isfinite(late_feasible) and late_feasible < tm.tolerance),
        "rest_visible": (tr["rest"] >= tm.rest_min) if case.spec.rest else True,
        "inlet_pressure": float(ports.min()) >= tm.p_inlet_min if len(ports) else False,
        "no_hold": not bool(np.any(res.status_of("phase") == Phase.HOLD)),
    }
    if case.spec.kind == "force_reversal" and 0.0 < case.spec.df <= tm.peak_limit_df:
        checks["peak_deviation"] = tr["peak"] <= tm.peak_limit
    return {k: bool(v) for k, v in checks.items()}


def evaluate(case: Case, res: Result, rig: RigParams | None = None) -> dict[str, Any]:
    """Metrics and verdict of one run on ``rig`` (default: the reference rig), a JSON-ready
    mapping."""
    rig = rig if rig is not None else load_rig()  # read once for every figure below
    w = _windows(case, res)
    tr = _tracking(case, res, w)
    limited, late_feasible, shortfall = _power_limit(res, w)
    phys_limited, v_phys, delivered, enough = _feasible(res, w, rig)
    short, oil_need, oil_held = _accumulator(res, rig, w.dt)
    seq = sequence_of(res.status_of("live"))
    exp = list(case.expected)
    checks = _checks(case, res, w, tr, seq, limited, late_feasible)
    if phys_limited:
        checks["feasible_velocity"] = enough
    reasons = [k for k, ok in checks.items() if not ok]
    if limited and not checks["settled"]:
        reasons.append("power_limited_request")
    ports = np.minimum(res.alg[:, L.A_P_A], res.alg[:, L.A_P_B])
    chambers = np.minimum(res.alg[:, L.A_P_PIST], res.alg[:, L.A_P_ROD])
    p_all = res.alg[:, [L.A_P_PIST, L.A_P_ROD, L.A_P_A, L.A_P_B]]
    return {
        "case": case.name,
        "group": case.spec.group,
        "kind": case.spec.kind,
        "v0_mm_s": round(case.spec.v0 * 1e3, 1),
        "force_kN": round((case.spec.force if case.spec.kind == "velocity_reversal"
                           else case.spec.f_mean) / 1e3, 3),
        "df_kN": round(case.spec.df / 1e3, 3),
        "expected_sequence": exp,
        "sequence": seq,
        "extra_switches": max(0, len(seq) - len(exp)),
        "peak_velocity_deviation_mm_s": _f(tr["peak"] * 1e3),
        "rms_velocity_deviation_mm_s": _f(tr["rms"] * 1e3),
        "late_velocity_deviation_mm_s": _f(tr["late"] * 1e3),
        "settling_time_s": _f(tr["settling"]),
        "rest_s": round(tr["rest"], 4),
        "rest_expected": case.spec.rest,
        "min_abs_pressure_bar": _f(float(ports.min()) / 1e5) if len(ports) else None,
        "min_chamber_pressure_bar": _f(float(chambers.min()) / 1e5) if len(chambers) else None,
        "peak_pressure_bar": _f(float(p_all.max()) / 1e5) if len(p_all) else None,
        "power_limited": limited,
        "power_shortfall_mm_s": _f(shortfall * 1e3),
        "late_deviation_from_limited_mm_s": _f(late_feasible * 1e3),
        #: from the rig's parameters, independent of the controller: the request exceeds
        #: what the drive can deliver; the feasible |v| and the share of it delivered
        "beyond_drive": phys_limited,
        "feasible_velocity_mm_s": _f(v_phys * 1e3),
        "feasible_delivered_pct": _f(delivered),
        #: the same for the accumulator: the request's extension needs more oil than it
        #: held at the start (informative; an ACC_LOW HOLD is then the physics' answer)
        "beyond_accumulator": short,
        "accumulator_oil_needed_l": _f(oil_need * 1e3),
        "accumulator_oil_held_l": _f(oil_held * 1e3),
        **_energies(res.energy),
        "events": len(res.events),
        #: the first HOLD's event text (its cause), None without one
        "hold_cause": next((f"{e.t:.3f} s {e.detail}" for e in res.events
                            if e.kind == "hold"), None),
        "error": res.error,
        "checks": checks,
        "passed": bool(not reasons),
        "fail_reasons": reasons,
    }
