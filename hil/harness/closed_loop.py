"""Controller and simulated rig in one process, at the control period (1 kHz).

Each period: the rig's sensors become the controller's inputs (all streams fresh, age 0,
unless a test injects something else) -> ``Controller.step`` -> the command goes to the
drives together with the rig's force set-point of the test case -> ``Plant.step``.
The controller's command acts in the next period (read -> step -> write).

>>> import numpy as np
>>> res = run(lambda t: 0.05 if t > 0.05 else 0.0, lambda t: -10e3, 0.4, x0=0.1)
>>> bool(res.v[-1] > 0.04)
True
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from eha_ctrl.controller import Controller
from eha_ctrl.observe import Observation, Sink
from eha_ctrl.paramfile import replace
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.types import Command, Event, Request, Sensors, Status, new_record
from firmware_model import slots as L
from hil.plant import Command as PlantCommand
from hil.plant import Plant
from hil.plant.params import RigParams, load_rig

Profile = Callable[[float], float]

# status channels recorded per period: the fields of eha_ctrl.types.Status, in its order
STATUS_NAMES = ("live", "requested", "phase", "faults", "hold", "v_req", "p_load",
                "throttle", "limits")
assert len(STATUS_NAMES) == len(Status._fields)
# the command array starts with the fields of eha_ctrl.types.Command, in its order
_NCMD = len(Command._fields)
assert (L.C_SPEED, L.C_ENABLE, L.C_TORQUE_LIMIT, L.C_I_LHP, L.C_I_LHR, L.C_DIFF_PIST,
        L.C_DIFF_ROD) == tuple(range(_NCMD))


@dataclass
class Result:
    """One closed-loop run, one row per period."""

    t: np.ndarray  # [s] end of each period
    v_case: np.ndarray  # velocity request of the case [m/s]
    f_case: np.ndarray  # rig force set-point [N]
    v: np.ndarray  # true rod velocity [m/s]
    x: np.ndarray  # true rod position [m]
    alg: np.ndarray  # (n, NALG) true pressures and forces
    meas: np.ndarray  # (n, NM)
    cmd: np.ndarray  # (n, NC) commands sent
    status: np.ndarray  # (n, len(STATUS_NAMES))
    energy: dict[str, float]
    events: list[Event] = field(default_factory=list)
    error: str = ""  # non-empty if the plant failed

    def status_of(self, name: str) -> np.ndarray:
        return self.status[:, STATUS_NAMES.index(name)]


def actuator_from_rig(rig: RigParams | None = None,
                      base: ControllerParams | None = None) -> ControllerParams:
    """Controller parameters whose ``actuator`` section is taken from a rig file.

    The controller keeps its own plain-number model of the actuator; this derives it from
    the simulated rig's parameters (data-sheet figures), e.g. before rerunning
    ``python -m eha_ctrl.tuning`` for another rig: write it with ``paramfile.dumps``.
    """
    r = rig if rig is not None else load_rig()
    b = base if base is not None else load_params()
    c = r.cylinder
    return replace(b, {
        "actuator.bore": c.bore, "actuator.rod": c.rod, "actuator.stroke": c.stroke,
        "actuator.dead_volume": c.dead_volume,
        "actuator.moving_mass": c.piston_mass + r.rig.moving_mass,
        "actuator.bulk_modulus": r.oil.bulk_modulus,
        "actuator.coulomb": 0.5 * (r.friction.coulomb_pos + r.friction.coulomb_neg),
        "actuator.viscous": r.friction.viscous,
        "actuator.displacement": r.pump.displacement, "actuator.pump_leakage": r.pump.leakage,
        "actuator.max_speed": r.inverter.max_speed, "actuator.peak_torque": r.inverter.peak_torque,
        "actuator.power_limit": r.inverter.power_limit,
        "actuator.pump_friction_torque": r.pump.friction_torque,
        "actuator.pump_pressure_torque": r.pump.pressure_torque,
        "actuator.lh_rated_flow": r.lh_valve.rated_flow,
        "actuator.lh_rated_dp": r.lh_valve.rated_dp,
        "actuator.lh_current_crack": r.lh_valve.current_crack,
        "actuator.lh_current_full": r.lh_valve.current_full,
        "actuator.lh_current_peak": r.lh_valve.current_max,
        "actuator.lh_time_constant": r.lh_valve.time_constant,
        "actuator.diff_switch_time": r.diff_valve.switch_time,
        "actuator.check_cracking": r.check_valve.cracking,
    }, source="rig.toml -> controller actuator")


def sensors_of(m: np.ndarray) -> Sensors:
    """Controller inputs from a sensor array (all streams fresh)."""
    v = m.tolist()
    return new_record(Sensors, (
        v[L.M_P_PIST], v[L.M_P_ROD], v[L.M_P_A], v[L.M_P_B], v[L.M_P_ACC], v[L.M_X],
        v[L.M_SPEED], v[L.M_TORQUE], int(v[L.M_INV_STATE]), v[L.M_DIFF_PIST] > 0.5,
        v[L.M_DIFF_ROD] > 0.5, v[L.M_VALVE_FAULT] > 0.5, math.nan, 0.0, 0.0, 0.0, 0.0,
    ))


def run(
    v_profile: Profile,
    f_profile: Profile,
    duration: float,
    *,
    x0: float = 0.05,
    p_acc0: float = 3.0e5,
    params: ControllerParams | None = None,
    rig: RigParams | None = None,
    seed: int = 0,
    x_profile: Profile | None = None,
    reset_at: float = math.inf,
    sink: Sink | None = None,
) -> Result:
    """Run the closed loop for ``duration`` [s] under the case's request and force profiles.

    ``sink``: every period's :class:`eha_ctrl.observe.Observation` goes to ``sink.put``
    (the live view); it only reads.
    """
    ctl = Controller(params)
    dt = ctl.params.period
    plant = Plant(rig, period=dt, x0=x0, force0=f_profile(0.0), p_acc0=p_acc0, seed=seed)
    n = int(round(duration / dt))
    t = dt * np.arange(1, n + 1)
    v_case = np.zeros(n)
    f_case = np.zeros(n)
    ys = np.zeros((n, L.NY))
    alg = np.zeros((n, L.NALG))
    meas = np.zeros((n, L.NM))
    cmds = np.zeros((n, L.NC))
    stats: list[Status] = []  # one array at the end: a tuple into a row costs more
    events: list[Event] = []
    st = ctl.initial_state()
    cmd = PlantCommand(enable=True, force=f_profile(0.0)).to_array()  # all streams fresh
    m = plant.step(cmd).copy()
    error = ""
    k = 0
    # the objects that exist now (modules, the DBC, parameters, the compiled plant: most of
    # the process) are kept out of the collector's reach while the loop runs, as in the
    # daemon's loop (eha_ctrl.period_sync): a full collection of them costs tens of ms
    gc.freeze()
    try:
        for k in range(n):
            tk = k * dt
            vr = v_profile(tk)
            xr = x_profile(tk) if x_profile is not None else math.nan
            sens, req = sensors_of(m), Request(vr, xr, tk >= reset_at)
            st, c, stat, ev = ctl.step(st, sens, req)
            if sink is not None:
                sink.put(Observation(k, tk, st, sens, req, c, stat, 0, ctl.params))
            if ev:
                events.extend(ev)
            cmd[:_NCMD] = c  # the Command's fields, bools as 0/1
            fk = f_profile(tk)
            cmd[L.C_FORCE] = fk
            try:
                m = plant.step(cmd)
            except Exception as exc:  # the plant's integrator failed: keep what ran
                error = f"{type(exc).__name__}: {exc}"[:400]
                break
            v_case[k], f_case[k] = vr, fk
            ys[k] = plant.y
            alg[k] = plant.alg
            meas[k] = m
            cmds[k] = cmd
            stats.append(stat)
        else:
            k = n
        status = np.array(stats, dtype=float).reshape(len(stats), len(STATUS_NAMES))
    finally:
        gc.unfreeze()
    sl = slice(0, k)
    return Result(t[sl], v_case[sl], f_case[sl], ys[sl, L.V].copy(), ys[sl, L.X].copy(),
                  alg[sl], meas[sl], cmds[sl], status, plant.energies(), events, error)
