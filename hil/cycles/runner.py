"""Run a scaled load cycle on the simulated rig and evaluate it.

``mode="closed"``: the controller with its outer position loop (:mod:`hil.harness.closed_loop`)
follows the position reference with the velocity reference as feed-forward, while the rig
applies the cycle's force. ``mode="open"``: no controller; the valves are sequenced from
the references (:func:`hil.cycles.openloop.feedforward_commands`), which shows what the
hydraulics do without feedback and is what the energy code can be checked on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil.cycles.energy import CycleEnergies, eha_stored_energy, run_energies
from hil.cycles.metrics import delay_ms, itae, rmse_mm
from hil.cycles.openloop import REFERENCE_VALVING, feedforward_commands
from hil.cycles.scaling import ScaledCycle
from hil.plant import L, Plant
from hil.plant.params import RigParams

__all__ = ["CycleRun", "MODES", "run_cycle", "evaluate", "closed_loop_available"]

MODES = ("closed", "open")


def closed_loop_available() -> str:
    """'' if the controller's closed loop can be imported, else the reason it cannot."""
    try:
        import hil.harness.closed_loop  # noqa: F401
    except Exception as exc:  # ImportError, or an error inside the controller package
        return f"{type(exc).__name__}: {exc}"
    return ""


@dataclass
class CycleRun:
    """One run of a cycle, one row per control period."""

    name: str
    mode: str
    t: np.ndarray  # [s] end of each period
    x_ref: np.ndarray  # [m]
    v_ref: np.ndarray  # [m/s] feed-forward of the cycle
    f_ref: np.ndarray  # [N] rig force set-point
    x: np.ndarray  # [m] true rod position
    v: np.ndarray  # [m/s] true rod velocity
    alg: np.ndarray  # (n, NALG)
    meas: np.ndarray  # (n, NM)
    cmd: np.ndarray  # (n, NC)
    v_req: np.ndarray  # [m/s] velocity the EHA was asked for (after the position loop)
    quadrant: np.ndarray  # live quadrant 0..4 (0 = standstill), nan if unknown
    energy: dict[str, float]  # the plant's integrated energies [J]
    stored_change: float  # plant stored energy end - start [J], nan if not known
    eha_stored_change: float  # the same inside the EHA boundaries [J], nan if not known
    events: list[Any] = field(default_factory=list)
    error: str = ""


def _lookup(a: np.ndarray, dt: float) -> Any:
    n = a.shape[0]

    def f(t: float) -> float:
        return float(a[min(max(int(round(t / dt)), 0), n - 1)])

    return f


def run_cycle(sc: ScaledCycle, rig: RigParams, *, mode: str, p_acc0: float,
              seed: int, controller_params: Any = None) -> CycleRun:
    """Run ``sc`` (sampled at the control period) on ``rig``; see the module docstring.

    ``p_acc0`` [Pa abs] is the accumulator pressure at the start, ``seed`` the sensor-noise
    seed, ``controller_params`` an ``eha_ctrl.params.ControllerParams`` (None: the
    controller's reference set; closed mode only).
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, but got {mode!r}")
    dt = float(sc.t[1] - sc.t[0])
    if mode == "closed":
        why = closed_loop_available()
        if why:
            raise RuntimeError("closed loop: expected hil.harness.closed_loop importable, "
                               f"but got {why}")
        from hil.harness import closed_loop

        res = closed_loop.run(_lookup(sc.v, dt), _lookup(sc.force, dt), sc.duration,
                              x0=float(sc.x[0]), p_acc0=p_acc0, params=controller_params,
                              rig=rig, seed=seed, x_profile=_lookup(sc.x, dt))
        if abs(res.t[1] - res.t[0] - dt) > 1e-12:
            raise ValueError(f"controller period: expected the cycle's {dt} s, but got "
                             f"{res.t[1] - res.t[0]} s")
        k = len(res.t)
        # the request of period k (time k*dt) is judged at its end, (k+1)*dt
        ref = slice(1, k + 1)
        xr = np.append(sc.x, sc.x[-1])[ref]
        vr = np.append(sc.v, sc.v[-1])[ref]
        return CycleRun(sc.name, mode, res.t, xr, vr, res.f_case, res.x, res.v, res.alg,
                        res.meas, res.cmd, res.status_of("v_req"), res.status_of("live"),
                        res.energy, math.nan, math.nan, list(res.events), res.error)
    cmds = feedforward_commands(rig, sc.v, sc.force, valving=REFERENCE_VALVING,
                                moving_velocity=2e-3, hysteresis=(-10e5, -6e5))
    plant = Plant(rig, period=dt, x0=float(sc.x[0]), force0=float(sc.force[0]),
                  p_acc0=p_acc0, seed=seed)
    e0, s0 = plant.stored_energy(), eha_stored_energy(plant.y, plant.params)
    tr = plant.run(cmds)
    n = tr.t.shape[0]
    xr = np.append(sc.x, sc.x[-1])[1:n + 1]
    vr = np.append(sc.v, sc.v[-1])[1:n + 1]
    quad = np.where(cmds[:, L.C_I_LHP] <= 0, 0,
                    np.where(sc.v > 0, np.where(cmds[:, L.C_DIFF_ROD] > 0, 1, 2),
                             np.where(cmds[:, L.C_DIFF_PIST] > 0, 3, 4)))
    return CycleRun(sc.name, mode, tr.t, xr, vr, sc.force.copy(), tr.x, tr.v, tr.alg,
                    tr.meas, cmds, sc.v.copy(), quad.astype(float), plant.energies(),
                    plant.stored_energy() - e0, eha_stored_energy(plant.y, plant.params) - s0,
                    [], "")


@dataclass(frozen=True)
class CycleMetrics:
    """Tracking and energy figures of one run."""

    rmse_mm: float  # position RMSE [mm]
    itae: float  # [m*s^2]
    delay_ms: float  # the EHA's velocity request (after the position loop) -> rod velocity [ms]
    delay_speed_ms: float  # velocity request -> velocity from the pump speed, f(rpm) [ms]
    delay_reference_ms: float  # the cycle's velocity reference -> rod velocity [ms], signed
    energies: CycleEnergies  # true accumulator flow
    energies_estimate: CycleEnergies  # accumulator flow estimated from v (paper)
    peak_power: float  # max |F*v| at the rod [W]

    def as_dict(self) -> dict[str, Any]:
        return {
            "rmse_mm": round(self.rmse_mm, 3), "itae": round(self.itae, 4),
            "delay_ms": round(self.delay_ms, 1),
            "delay_speed_ms": round(self.delay_speed_ms, 1),
            "delay_reference_ms": round(self.delay_reference_ms, 1),
            "peak_power_W": round(self.peak_power, 1),
            "energies_J": {k: round(v, 2) for k, v in self.energies.as_dict().items()},
            "energies_estimate_J": {k: round(v, 2)
                                    for k, v in self.energies_estimate.as_dict().items()},
        }


def pump_velocity(run: CycleRun, rig: RigParams) -> np.ndarray:
    """Rod velocity the pump speed alone would give [m/s] (no leakage; f(rpm) in Fig. 4.4)."""
    c = rig.cylinder
    q = rig.pump.displacement * run.meas[:, L.M_SPEED] / (2 * math.pi)
    piston_high = (run.quadrant == 1) | (run.quadrant == 4)
    return np.where(piston_high, q / c.area_piston, q / c.area_annulus)


def evaluate(run: CycleRun, rig: RigParams, *, max_lag: float) -> CycleMetrics:
    """RMSE, ITAE, delays (cross-correlation up to ``max_lag`` [s]) and energies of a run."""
    en = {f: run_energies(run.t, run.v, run.alg, run.meas, rig, accumulator_flow=f,
                          stored_change=0.0) for f in ("true", "estimate")}
    return CycleMetrics(
        rmse_mm=rmse_mm(run.x_ref, run.x),
        itae=itae(run.t, run.x_ref, run.x),
        delay_ms=delay_ms(run.t, run.v_req, run.v, max_lag=max_lag),
        delay_speed_ms=delay_ms(run.t, run.v_req, pump_velocity(run, rig), max_lag=max_lag),
        delay_reference_ms=delay_ms(run.t, run.v_ref, run.v, max_lag=max_lag),
        energies=en["true"], energies_estimate=en["estimate"],
        peak_power=float(np.max(np.abs(run.alg[:, L.A_F_LC] * run.v))),
    )
