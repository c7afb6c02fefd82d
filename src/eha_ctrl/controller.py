"""The composed controller: one pure step of all blocks (docs/control.md).

Order within a period: supervisor (freshness, limits, HOLD) -> outer position loop ->
stroke-end and power limits of the request -> quadrant request (hysteresis) ->
synchroniser (valves, motor mode, which quadrant is live) -> active throttling / valve
field -> motor speed synchronisation -> commands and status.

``step`` touches no clock and no I/O: time enters as ``dt`` and the state's own clock,
so the same controller runs in-process, on a bus and in replay, bit-identical.

>>> from eha_ctrl.types import Sensors, Request
>>> ctl = Controller()
>>> st = ctl.initial_state()
>>> sens = Sensors(p_pist=35e5, p_rod=3e5, p_a=3e5, p_b=3e5, p_acc=3e5, x=0.1)
>>> st, cmd, status, ev = ctl.step(st, sens, Request(v=0.05))
>>> status.requested.name, status.phase.name, cmd.diff_rod
('Q1', 'OPENING', False)
"""

from __future__ import annotations

from typing import NamedTuple

from eha_ctrl import position, quadrant, sequencer, speed_sync, supervisor, throttle
from eha_ctrl.boundaries import speed_max_power, v_max_power
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.types import (
    NO_EVENTS,
    P_HOLD,
    Q_NONE,
    Q_Q1,
    Q_Q3,
    Q_Q4,
    V_CLOSED,
    V_FIELD,
    V_METER,
    V_OPEN,
    V_PRESET,
    Command,
    Event,
    Request,
    Sensors,
    Status,
    Valve,
    new_record,
)

_METERING = (V_METER, V_FIELD, V_PRESET)


class ControllerState(NamedTuple):
    sup: supervisor.SupervisorState = supervisor.SupervisorState()
    pos: position.PositionState = position.PositionState()
    quad: quadrant.QuadrantState = quadrant.QuadrantState()
    sync: sequencer.SyncState = sequencer.SyncState()
    thr: throttle.ThrottleState = throttle.ThrottleState()
    thr_valve: int = 0  # 0 none, 1 LH_pist, 2 LH_rod: which valve the throttle state is for
    spd: speed_sync.SpeedState = speed_sync.SpeedState()
    t: float = 0.0  # controller time [s]
    pending: int = 0  # Fault bits raised by a block last period
    i_lp_pist: float = 0.0  # low-passed LH current commands of the spool-lag lead [A]
    i_lp_rod: float = 0.0


class ControllerInputs(NamedTuple):
    sensors: Sensors
    request: Request


def _valve_current(
    mode: Valve, peak: bool, pist: bool, v: float, s: Sensors, p_load: float,
    thr_state: throttle.ThrottleState, params: ControllerParams, dt: float,
) -> tuple[float, throttle.ThrottleState, bool]:
    """(current [A], throttle state, throttle engaged) of one LH valve."""
    a = params.actuator
    if mode == V_CLOSED:
        return 0.0, thr_state, False
    if mode == V_OPEN:
        return (a.lh_current_peak if peak else a.lh_current_full), thr_state, False
    av = v if v >= 0.0 else -v
    if pist:
        q, p_ch, p_port, qd = a.area_piston * av, s.p_pist, s.p_a, Q_Q3
    else:
        q, p_ch, p_port, qd = a.area_annulus * av, s.p_rod, s.p_b, Q_Q1
    if mode == V_FIELD:
        tp = params.throttle
        dp = p_ch - p_port
        return throttle.field_current(a, q, dp if dp > tp.dp_floor else tp.dp_floor), \
            throttle.ThrottleState(), False
    if mode == V_PRESET:  # the target pump quadrant's port will be at the accumulator
        dp = throttle.dp_setpoint(params, qd, p_load, s.p_acc, s.p_acc)
        return throttle.field_current(a, q, dp), throttle.ThrottleState(), False
    p_in = s.p_rod if pist else s.p_pist
    st, out, _ = throttle.step(
        thr_state, new_record(throttle.ThrottleInputs, (qd, q, p_load, s.p_acc, p_in, p_port)),
        params, dt)
    return out.current, st, out.engaged


def step(
    state: ControllerState, inp: ControllerInputs, params: ControllerParams, dt: float
) -> tuple[ControllerState, Command, Status, tuple[Event, ...]]:
    """One control period: (state, command, status, events)."""
    return _step(state, inp.sensors, inp.request, params, dt)


def _step(
    state: ControllerState, s: Sensors, r: Request, params: ControllerParams, dt: float
) -> tuple[ControllerState, Command, Status, tuple[Event, ...]]:
    (sup0, pos0, quad0, sync0, thr0, thr_valve0, spd0, t, pending, i_lp_pist,
     i_lp_rod) = state  # unpacked once: a local reads in a fraction of a field's time
    t += dt
    a = params.actuator
    x, p_pist, p_rod, p_a, p_b = s.x, s.p_pist, s.p_rod, s.p_a, s.p_b
    sup_st, sup, ev_sup = supervisor.step(
        sup0, new_record(supervisor.SupervisorInputs, (s, r, t, pending, i_lp_pist, i_lp_rod)),
        params, dt)
    hold = sup.hold
    pos_st, v, _ = position.step(
        pos0, new_record(position.PositionInputs, (r.v, r.x_ref, x)), params, dt)
    v = 0.0 if hold else supervisor.stroke_limit(v, x, params)
    # power limit of the drive at the present pump pressure difference
    live0 = sync0.live  # the quadrant live in the last period
    area = a.area_piston if (live0 in (Q_Q1, Q_Q4) or
                             (live0 == Q_NONE and v >= 0.0)) else a.area_annulus
    dp_pump = p_a - p_b
    margin = params.speed.power_margin
    w_pow = speed_max_power(a, dp_pump, margin)
    if v != 0.0:
        v_pow = v_max_power(a, area, dp_pump, margin, 1 if v > 0.0 else -1, w_pow,
                            speed_sync.leakage_of(spd0, params))
        if v > v_pow:
            v = v_pow
        elif v < -v_pow:
            v = -v_pow
    quad_st, requested, ev_q = quadrant.step(
        quad0, new_record(quadrant.QuadrantInputs, (v, p_pist, p_rod, t, live0)), params, dt)
    sync_st, so, ev_s = sequencer.step(
        sync0, new_record(sequencer.SyncInputs, (requested, v, s, hold, t)), params, dt)
    (live, phase, lhp, lhr, peak_pist, peak_rod, diff_pist, diff_rod, motor, motor_q, v_motor,
     port_a, p_target, _, fault) = so
    p_load = quad_st.p_load
    # one throttle state, for whichever valve meters
    which = 1 if lhp in _METERING else (2 if lhr in _METERING else 0)
    thr = thr0 if which == thr_valve0 else throttle.ThrottleState()
    # closed and open valves inline (most periods); metering ones through _valve_current
    if lhp == V_CLOSED:
        i_p, eng_p = 0.0, False
    elif lhp == V_OPEN:
        i_p, eng_p = (a.lh_current_peak if peak_pist else a.lh_current_full), False
    else:
        i_p, thr, eng_p = _valve_current(lhp, peak_pist, True, v, s, p_load, thr, params, dt)
    if lhr == V_CLOSED:
        i_r, eng_r = 0.0, False
    elif lhr == V_OPEN:
        i_r, eng_r = (a.lh_current_peak if peak_rod else a.lh_current_full), False
    else:
        i_r, thr, eng_r = _valve_current(lhr, peak_rod, False, v, s, p_load, thr, params, dt)
    # lead on the open-loop valve moves of a switch (FIELD, PRESET): (1 + tau_v s)/(1 + tau_f s)
    sy = params.sync
    a_f = dt / (sy.valve_lead_filter + dt)
    lp_p = i_lp_pist + a_f * (i_p - i_lp_pist)
    lp_r = i_lp_rod + a_f * (i_r - i_lp_rod)
    if sy.valve_lead > 0.0:
        g = sy.valve_lead / sy.valve_lead_filter
        i_hi = a.lh_current_peak
        if lhp in (V_FIELD, V_PRESET):
            i_p = min(i_hi, max(0.0, g * i_p + (1.0 - g) * lp_p))
        if lhr in (V_FIELD, V_PRESET):
            i_r = min(i_hi, max(0.0, g * i_r + (1.0 - g) * lp_r))
    spd_st, sp, _ = speed_sync.step(
        spd0,
        new_record(speed_sync.SpeedInputs, (motor, int(motor_q), v_motor, p_a, p_b, p_load,
                                            p_target, port_a, w_pow, s.speed, sup_st.v_est)),
        params, dt)
    speed, torque_limit, limits = sp
    if phase == P_HOLD:
        speed = 0.0  # HOLD: motor to zero speed
    cmd = new_record(Command, (speed, True, torque_limit, i_p, i_r, diff_pist, diff_rod))
    status = new_record(Status, (live, requested, phase, sup.faults | sup_st.latched, hold, v,
                                 p_load, eng_p or eng_r, limits))
    new = new_record(ControllerState, (sup_st, pos_st, quad_st, sync_st, thr, which, spd_st, t,
                                       fault, lp_p, lp_r))
    events = (ev_sup + ev_q + ev_s) if (ev_sup or ev_q or ev_s) else NO_EVENTS
    return new, cmd, status, events


class Controller:
    """The controller with its parameters; ``step`` is pure (state in, state out)."""

    def __init__(self, params: ControllerParams | None = None) -> None:
        self.params = params if params is not None else load_params()

    def initial_state(self) -> ControllerState:
        """At rest, standstill, valves closed, no fault."""
        return ControllerState()

    def step(
        self, state: ControllerState, sensors: Sensors, request: Request,
        dt: float | None = None,
    ) -> tuple[ControllerState, Command, Status, tuple[Event, ...]]:
        """One period (dt defaults to the parameter ``period``)."""
        return _step(state, sensors, request, self.params,
                     self.params.period if dt is None else dt)
