"""Loop tuning as code: linearised loops at operating points, PI gains, margins.

Rerun for your rig with ``python -m eha_ctrl.tuning [--params controller.toml]``. The
numbers come from the controller's own ``actuator`` section (plain numbers, no simulator),
plus a few operating-point assumptions that are arguments here.

Loops (all with the control period as a dead time, Pade-approximated):

- hydraulic mode: oil springs of both chambers against the moving mass,
  k_h = B*(A_pist^2/V_pist + A_ann^2/V_rod), omega_h = sqrt(k_h/m);
- outer position PI: the displacement-controlled velocity follows the request through
  the drive's speed loop (first order, ``speed_time_constant``), x = v/s;
- active throttling PI on the drop command: field -> spool lag -> outflow-chamber
  pressure -> inflow chamber (static gain 1 in the scaled units of ``throttle``) through
  the hydraulic mode (damping ratio ``zeta_h``);
- pre-pressurisation PI: motor speed -> pump port pressure (B*D/V_port integrator)
  through the speed loop.

>>> r = design(load_params())
>>> r["hydraulic_hz"] > 40
True
>>> all(m["phase_margin_deg"] >= 45 and m["gain_margin_db"] >= 6 for m in r["loops"].values())
True
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import control
import numpy as np

from eha_ctrl.params import ControllerParams, load_params

PORT_VOLUME = 2.0e-5  # [m^3] pump port up to the valves (valve block passages)


def hydraulic_frequency(params: ControllerParams, x: float | None = None) -> float:
    """Undamped hydraulic natural frequency [rad/s] at rod position x [m] (mid-stroke)."""
    a = params.actuator
    x = 0.5 * a.stroke if x is None else x
    vp = a.dead_volume + a.area_piston * x
    vr = a.dead_volume + a.area_annulus * (a.stroke - x)
    k = a.bulk_modulus * (a.area_piston**2 / vp + a.area_annulus**2 / vr)
    return math.sqrt(k / a.moving_mass)


def _delay(t: float) -> control.TransferFunction:
    num, den = control.pade(t, 2)
    return control.tf(num, den)


def _pi(kp: float, ki: float) -> control.TransferFunction:
    return control.tf([kp, ki], [1.0, 0.0])


def _margins(loop: control.TransferFunction) -> dict[str, float]:
    gm, pm, wg, wp = control.margin(loop)
    gm_db = 20.0 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    return {"gain_margin_db": round(gm_db, 1), "phase_margin_deg": round(float(pm), 1),
            "crossover_rad_s": round(float(wp), 1) if np.isfinite(wp) else math.nan}


def position_loop(params: ControllerParams) -> control.TransferFunction:
    """Open loop of the outer position PI."""
    tm, t = params.actuator.speed_time_constant, params.period
    plant = control.tf([1.0], [tm, 1.0, 0.0]) * _delay(1.5 * t)
    return _pi(params.position.kp, params.position.ki) * plant


def throttle_loop(params: ControllerParams, zeta_h: float = 0.3) -> control.TransferFunction:
    """Open loop of the active-throttling PI (drop command to scaled inflow error)."""
    a, t = params.actuator, params.period
    wh = hydraulic_frequency(params)
    spool = control.tf([1.0], [a.lh_time_constant, 1.0])
    mode = control.tf([wh**2], [1.0, 2.0 * zeta_h * wh, wh**2])
    return _pi(params.throttle.kp, params.throttle.ki) * spool * mode * _delay(1.5 * t)


def prepress_loop(params: ControllerParams) -> control.TransferFunction:
    """Open loop of the pre-pressurisation: speed command to pump port pressure."""
    a, t = params.actuator, params.period
    k = a.bulk_modulus * a.disp_rad / PORT_VOLUME  # [Pa/rad]
    plant = control.tf([k], [a.speed_time_constant, 1.0, 0.0]) * _delay(1.5 * t)
    return _pi(params.sync.prepress_gain, params.sync.prepress_ki) * plant


def suggest_pi(plant: control.TransferFunction, w_c: float, pm_min: float = 60.0,
               ) -> tuple[float, float]:
    """PI (kp, ki) with crossover w_c [rad/s] and the integrator corner at w_c/5."""
    mag = float(np.abs(plant(1j * w_c)))
    kp = 1.0 / mag
    ki = kp * w_c / 5.0
    return kp, ki


def design(params: ControllerParams, zeta_h: float = 0.3) -> dict[str, Any]:
    """Hydraulic frequency, the loops' margins with the given gains, suggested gains."""
    a = params.actuator
    wh = hydraulic_frequency(params)
    loops = {
        "position": _margins(position_loop(params)),
        "throttle": _margins(throttle_loop(params, zeta_h)),
        "prepress": _margins(prepress_loop(params)),
    }
    pos_plant = control.tf([1.0], [a.speed_time_constant, 1.0, 0.0]) * _delay(1.5 * params.period)
    kp_x, ki_x = suggest_pi(pos_plant, 1.0 / (10.0 * a.speed_time_constant))
    spool = control.tf([1.0], [a.lh_time_constant, 1.0])
    thr_plant = spool * _delay(1.5 * params.period)
    kp_t, ki_t = suggest_pi(thr_plant, 1.0 / (1.5 * a.lh_time_constant))
    # prepress: crossover 1/(2 tau_drive) on the port's B*D/V integrator
    pp_gain = PORT_VOLUME / (2.0 * a.speed_time_constant * a.bulk_modulus * a.disp_rad)
    return {
        "hydraulic_rad_s": round(wh, 1),
        "hydraulic_hz": round(wh / (2.0 * math.pi), 1),
        "loops": loops,
        "suggested": {
            "position.kp": round(kp_x, 2), "position.ki": round(ki_x, 2),
            "throttle.kp": round(kp_t, 2), "throttle.ki": round(ki_t, 1),
            "sync.prepress_gain": float(f"{pp_gain:.3g}"),
        },
    }


def main(argv: list[str] | None = None) -> int:
    """Print the tuning report; exit 1 if a loop misses 45 deg / 6 dB."""
    ap = argparse.ArgumentParser(prog="python -m eha_ctrl.tuning")
    ap.add_argument("--params", default=None, help="controller TOML (the shipped set if omitted)")
    ap.add_argument("--zeta-h", type=float, default=0.3, help="damping of the hydraulic mode")
    args = ap.parse_args(argv)
    p = load_params(args.params)
    r = design(p, args.zeta_h)
    print(f"hydraulic natural frequency: {r['hydraulic_hz']} Hz ({r['hydraulic_rad_s']} rad/s)")
    print(f"{'loop':10s} {'PM [deg]':>9s} {'GM [dB]':>8s} {'w_c [rad/s]':>12s}")
    ok = True
    for name, m in r["loops"].items():
        good = m["phase_margin_deg"] >= 45.0 and m["gain_margin_db"] >= 6.0
        ok &= good
        print(f"{name:10s} {m['phase_margin_deg']:9.1f} {m['gain_margin_db']:8.1f} "
              f"{m['crossover_rad_s']:12.1f}  {'ok' if good else 'BELOW 45 deg / 6 dB'}")
    print("suggested gains (crossover: position 1/(10 tau_drive), throttle 1/(1.5 tau_spool), "
          "prepress 1/(2 tau_drive)):")
    for k, v in r["suggested"].items():
        print(f"  {k} = {v}")
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
