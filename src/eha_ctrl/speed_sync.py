"""Motor speed synchronisation: displacement control of the cylinder velocity.

The pump must carry the flow of the high-pressure chamber: A_pist*v in Q1/Q4,
A_ann*v in Q2/Q3. Leakage (laminar, from the high to the low port) is made up:

    omega = (A_high*v + k_leak*(p_A - p_B)) / D        [rad/s], + = B -> A

which is ``Q/(D*eta_v)`` in pump mode and ``Q*eta_v/D`` in motor mode with the
volumetric efficiency eta_v = 1 - k_leak*|dp|/(D*|omega|): one signed formula divides in
pump mode and multiplies in motor mode. In pump mode the chamber flow is also divided by
1 - |dp|/B: the pump displaces oil at the low port, the chamber takes it compressed.
A high-passed load-pressure feedback removes flow while the load pressure rises (damping
of the oil-spring/mass mode). Limits: speed, the drive's shaft power limit at the
measured dp (pump friction torques included), and a torque limit from the measured dp
(overload protection: the motor gets only the torque the present pressure needs plus a
reserve, never more than the torque at ``p_max``).

The leakage coefficient k_leak is estimated online (``leak_adapt_time`` > 0): oil
temperature and wear move it by a factor of several (hot oil thins, worn gaps widen), and
every period's flow rests on it. Where the flow balance is observable — a quadrant live
and steady for ``leak_settle_time``, |dp| >= ``leak_min_dp``, |v| >= ``leak_min_velocity``
— the measured motor speed and rod velocity (both low-passed alike, ``supervisor.v_filter``)
give the leakage that closes it,

    k_inst = (D*omega_meas - A_high*v_meas [/(1 - |dp|/B) in pump mode]) / (p_A - p_B),

which the estimate follows with the time constant ``leak_adapt_time``. A
pre-pressurisation at |dp| >= ``leak_min_dp`` with the LH valves closed gives it too (v = 0:
the pump's flow is the leakage), with the shorter ``leak_prepress_time`` (no rod velocity
enters, and the phase has its timeout). The estimate is bounded to ``leak_range`` times the
data-sheet value (``actuator.pump_leakage``, its start). It stands
for the pump's and the cylinder's cross-port leakage together, which the balance cannot
tell apart and which the flow must make up alike. The power limit uses it too.

>>> from eha_ctrl.params import load_params
>>> P = load_params()
>>> s0 = SpeedState(v_cmd=0.1)                # already following 0.1 m/s
>>> s, out, _ = step(s0, SpeedInputs(Motor.FOLLOW, 1, 0.1, 50e5, 3e5, 0.0, 0.0), P, 1e-3)
>>> round(out.speed)                       # 0.1 m/s extending in Q1
372
"""

from __future__ import annotations

import math
from typing import NamedTuple

from eha_ctrl.boundaries import compression, pump_torque, speed_max_power
from eha_ctrl.params import ControllerParams
from eha_ctrl.types import M_FOLLOW, M_PREPRESS, M_RUNDOWN, Motor, new_record

LIMIT_SPEED = 1
LIMIT_POWER = 2
PREPRESS_MAX_SPEED = 150.0  # [rad/s] pre-pressurisation moves tiny volumes


class SpeedState(NamedTuple):
    p_lp: float = 0.0  # low-passed p_load [Pa] (the high-pass is p_load - p_lp)
    primed: bool = False
    pp_integ: float = 0.0  # pre-pressurisation integrator [rad/s]
    v_cmd: float = 0.0  # rate-limited velocity of the last FOLLOW period [m/s]
    w_lp: float = 0.0  # low-passed speed command of the drive-lag lead [rad/s]
    k_leak: float = -1.0  # leakage estimate [m^3/(s*Pa)] (< 0: not started, nominal)
    w_meas: float = 0.0  # low-passed measured motor speed [rad/s]
    t_steady: float = 0.0  # time in FOLLOW with the same quadrant [s]
    quadrant: int = 0  # the last period's quadrant


class SpeedInputs(NamedTuple):
    mode: Motor
    quadrant: int  # 1..4: which chamber area carries the pump flow
    v: float  # velocity to realise [m/s]; RUNDOWN: the fraction of the make-up left [-]
    p_a: float  # [Pa]
    p_b: float  # [Pa]
    p_load: float  # [Pa]
    p_target: float  # PREPRESS: chamber pressure the port is brought to [Pa]
    port_a: bool = True  # PREPRESS: True = pressurise port A, False = port B
    w_pow: float = -1.0  # speed_max_power at p_a - p_b if the caller has it [rad/s] (< 0: none)
    speed_meas: float = math.nan  # measured motor speed [rad/s] (NaN: none, no learning)
    v_meas: float = math.nan  # measured rod velocity, low-passed [m/s] (NaN: none)


class SpeedOutputs(NamedTuple):
    speed: float  # [rad/s]
    torque_limit: float  # [N*m]
    limits: int


def high_area(params: ControllerParams, quadrant: int) -> float:
    """Area [m^2] whose flow the pump carries in a quadrant."""
    a = params.actuator
    return a.area_piston if quadrant in (1, 4) else a.area_annulus


def step(
    state: SpeedState, inp: SpeedInputs, params: ControllerParams, dt: float
) -> tuple[SpeedState, SpeedOutputs, tuple[()]]:
    """One period of speed synchronisation."""
    a, sp = params.actuator, params.speed
    # unpacked once: a local reads in a fraction of a named field's time
    mode, quadrant, v, p_a, p_b, p_load, p_target, port_a, w_pow, speed_meas, v_meas = inp
    p_lp, primed, pp_integ0, v_cmd0, w_lp, k, w_meas, t_steady, quadrant0 = state
    d = a.disp_rad
    dp = p_a - p_b
    if primed:
        p_lp = p_lp + dt / (sp.feedback_time + dt) * (p_load - p_lp)
    else:
        p_lp = p_load
    # the leakage estimate (see the module's docstring)
    if k < 0.0:
        k = a.pump_leakage
    if speed_meas == speed_meas:  # not NaN
        w_meas += dt / (params.supervisor.v_filter + dt) * (speed_meas - w_meas)
    t_steady = t_steady + dt if (mode == M_FOLLOW and quadrant == quadrant0) else 0.0
    if sp.leak_adapt_time > 0.0 and speed_meas == speed_meas and abs(dp) >= sp.leak_min_dp:
        tau = sp.leak_adapt_time
        if mode == M_PREPRESS:
            q = 0.0  # LH valves closed: the pump's flow goes into leakage (and the port's
            # small capacitance, a few % of it while the pressure rises)
            tau = sp.leak_prepress_time
        elif (t_steady >= sp.leak_settle_time and v_meas == v_meas
              and abs(v_meas) >= sp.leak_min_velocity):
            q = _displaced(params, high_area(params, quadrant) * v_meas, dp)
        else:
            tau = -1.0  # not observable this period
        if tau > 0.0:
            k += dt / (tau + dt) * ((d * w_meas - q) / dp - k)
            lo, hi = sp.leak_range
            k0 = a.pump_leakage
            k = min(hi * k0, max(lo * k0, k))
    leak = k * dp
    pp_integ = 0.0
    v_cmd = 0.0
    if mode == M_FOLLOW:
        # after a rest the request is caught up with a bounded acceleration
        dv = sp.accel_limit * dt
        v_cmd = min(v_cmd0 + dv, max(v_cmd0 - dv, v))
        q = high_area(params, quadrant) * v_cmd
        q -= sp.pressure_feedback * (p_load - p_lp)
        w = (_displaced(params, q, dp) + leak) / d
    elif mode == M_PREPRESS:  # PI on the port pressure, leakage made up
        sy = params.sync
        e = p_target - p_a if port_a else -(p_target - p_b)
        w_pi = sy.prepress_gain * e + pp_integ0
        if -PREPRESS_MAX_SPEED < w_pi < PREPRESS_MAX_SPEED:
            pp_integ = pp_integ0 + sy.prepress_ki * e * dt
        else:
            pp_integ = pp_integ0
        # far from the target the drive gets at least prepress_min_speed: at a few rad/s
        # its speed loop barely turns the pump against friction
        if e > sy.prepress_tolerance and w_pi < sy.prepress_min_speed:
            w_pi = sy.prepress_min_speed
        elif e < -sy.prepress_tolerance and w_pi > -sy.prepress_min_speed:
            w_pi = -sy.prepress_min_speed
        w = leak / d + w_pi
        w = min(PREPRESS_MAX_SPEED, max(-PREPRESS_MAX_SPEED, w))
    else:  # ZERO: the leakage made up; RUNDOWN: the fraction ``v`` of it left
        w = leak / d if mode != M_RUNDOWN else v * leak / d
        w = min(PREPRESS_MAX_SPEED, max(-PREPRESS_MAX_SPEED, w))
    # lead (1 + tau_d s)/(1 + tau_f s) on the speed command: the drive's lag is compensated,
    # so a mode switch's speed step (area ratio 1/alpha) arrives in a few ms, not ~40 ms
    w_lp = w_lp + dt / (sp.lead_filter + dt) * (w - w_lp)
    if sp.lead_time > 0.0 and mode == M_FOLLOW:
        w = w_lp + sp.lead_time / sp.lead_filter * (w - w_lp)
    limits = 0
    t_dp = pump_torque(a, dp)
    w_max = a.max_speed_rad
    if w_pow < 0.0:
        w_pow = speed_max_power(a, dp, sp.power_margin, t_dp)
    if w_pow < w_max:
        w_max = w_pow
        if abs(w) > w_max:
            limits |= LIMIT_POWER
    elif abs(w) > w_max:
        limits |= LIMIT_SPEED
    if w > w_max:
        w = w_max
    elif w < -w_max:
        w = -w_max
    t_cap = params.torque_cap
    t_lim = t_dp + sp.torque_reserve
    if t_lim < sp.torque_min:
        t_lim = sp.torque_min
    if t_lim > t_cap:
        t_lim = t_cap
    return (new_record(SpeedState, (p_lp, True, pp_integ, v_cmd, w_lp, k, w_meas, t_steady,
                                    quadrant)),
            new_record(SpeedOutputs, (w, t_lim, limits)), ())


def _displaced(params: ControllerParams, q: float, dp: float) -> float:
    """The flow [m^3/s] the pump displaces for chamber flow ``q`` at pump dp [Pa]: in pump
    mode (q in the direction of dp) the delivered oil is compressed by dp on its way."""
    return q / compression(params.actuator, dp) if q * dp > 0.0 else q


def leakage_of(state: SpeedState, params: ControllerParams) -> float:
    """The leakage coefficient in use [m^3/(s*Pa)]: the estimate, or the data sheet's."""
    return state.k_leak if state.k_leak >= 0.0 else params.actuator.pump_leakage
