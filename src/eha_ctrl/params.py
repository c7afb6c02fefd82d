"""Controller parameters: a frozen, validated tree with units, loaded from TOML.

The reference set ships as ``eha_ctrl/data/controller.toml``. The ``actuator``
section is the controller's own model of the actuator (areas, pump, valves): the
controller is deployable without the simulator, so it takes plain numbers here.

>>> p = load_params()
>>> round(p.actuator.alpha, 3)
0.673
>>> p.quadrant.ext_enter_q2 / 1e5
-10.0
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import load_toml, param
from eha_ctrl.types import Quadrant
from eha_ctrl.units import RPM, annulus_area, piston_area

TRANSITIONS = tuple(f"Q{a}>Q{b}" for a in range(1, 5) for b in range(1, 5) if a != b)


@dataclass(frozen=True)
class Actuator:
    """The controller's model of the actuator (data-sheet figures)."""

    bore: float = param("m", 0.005, 0.5, doc="piston diameter")
    rod: float = param("m", 0.002, 0.45, doc="rod diameter")
    stroke: float = param("m", 0.01, 5.0)
    dead_volume: float = param("m^3", 1e-6, 0.05, doc="per chamber incl. hose (tuning)")
    moving_mass: float = param("kg", 0.1, 1e5, doc="everything moving with the rod (tuning)")
    bulk_modulus: float = param("Pa", 1e7, 1e10, doc="effective (tuning)")
    coulomb: float = param("N", 0.0, 1e5, doc="cylinder Coulomb friction")
    viscous: float = param("N*s/m", 0.0, 1e6, doc="cylinder viscous friction")
    displacement: float = param("m^3/rev", 1e-7, 1e-3)
    pump_leakage: float = param("m^3/(s*Pa)", 0.0, 1e-9, doc="laminar A<->B leakage")
    max_speed: float = param("rpm", 100.0, 30000.0)
    peak_torque: float = param("N*m", 0.1, 1000.0)
    power_limit: float = param("W", 10.0, 1e6, doc="mechanical power limit of the drive")
    pump_friction_torque: float = param("N*m", 0.0, 100.0, doc="for the power/torque budget")
    pump_pressure_torque: float = param("N*m/Pa", 0.0, 1e-5, doc="friction torque per |dp|")
    pump_viscous_torque: float = param("N*m*s/rad", 0.0, 1.0, doc="friction torque per |omega|")
    speed_time_constant: float = param("s", 1e-4, 1.0, doc="drive speed loop, first-order fit")
    rotor_inertia: float = param("kg*m^2", 1e-6, 10.0, doc="motor rotor + pump (the speed ramp)")
    lh_rated_flow: float = param("m^3/s", 1e-6, 0.1, doc="LH valve fully open")
    lh_rated_dp: float = param("Pa", 1e3, 1e7, doc="at lh_rated_flow")
    lh_current_crack: float = param("A", 0.0, 5.0, doc="opening starts")
    lh_current_full: float = param("A", 0.01, 5.0, doc="fully open (hold current)")
    lh_current_peak: float = param("A", 0.01, 10.0, doc="peak current for fast opening")
    lh_time_constant: float = param("s", 1e-4, 1.0, doc="spool lag")
    diff_switch_time: float = param("s", 1e-3, 1.0)
    check_cracking: float = param("Pa", 0.0, 1e6, doc="check valves")

    @cached_property
    def area_piston(self) -> float:
        """[m^2]"""
        return piston_area(self.bore)

    @cached_property
    def area_annulus(self) -> float:
        """[m^2]"""
        return annulus_area(self.bore, self.rod)

    @cached_property
    def alpha(self) -> float:
        """Area ratio A_ann/A_pist [-]."""
        return self.area_annulus / self.area_piston

    @cached_property
    def disp_rad(self) -> float:
        """Displacement per radian [m^3/rad]."""
        return self.displacement / (2.0 * math.pi)

    @cached_property
    def max_speed_rad(self) -> float:
        """[rad/s]"""
        return self.max_speed * RPM

    @cached_property
    def lh_k(self) -> float:
        """LH flow coefficient at full opening [m^3/(s*sqrt(Pa))]."""
        return self.lh_rated_flow / math.sqrt(self.lh_rated_dp)

    def validate(self) -> None:
        if self.rod >= self.bore:
            raise ParamError(
                f"key 'actuator.rod' [m]: expected value < actuator.bore = {self.bore}, "
                f"but got {self.rod}"
            )
        if not self.lh_current_crack < self.lh_current_full <= self.lh_current_peak:
            raise ParamError(
                "key 'actuator.lh_current_full' [A]: expected lh_current_crack < "
                "lh_current_full <= lh_current_peak, but got "
                f"{self.lh_current_crack}, {self.lh_current_full}, {self.lh_current_peak}"
            )


@dataclass(frozen=True)
class QuadrantParams:
    """Active hysteresis on the filtered load pressure p_load = p_pist - alpha*p_rod."""

    ext_enter_q2: float = param("Pa", -1e7, 1e7, doc="extending: Q1 -> Q2 below this")
    ext_return_q1: float = param("Pa", -1e7, 1e7, doc="extending: Q2 -> Q1 above this")
    ret_enter_q4: float = param("Pa", -1e7, 1e7, doc="retracting: Q3 -> Q4 above this")
    ret_return_q3: float = param("Pa", -1e7, 1e7, doc="retracting: Q4 -> Q3 below this")
    filter_time: float = param("s", 0.0, 1.0, doc="first-order filter on p_load")
    direction_deadband: float = param("m/s", 0.0, 0.1, doc="|v_req| below: no direction")
    standstill_time: float = param("s", 0.0, 10.0, doc="in the dead band this long: NONE")
    switch_min_velocity: float = param(
        "m/s", 0.0, 1.0, doc="below this |v_req| no load-driven switch (stopping)")
    switch_force_margin: float = param(
        "Pa", 0.0, 1e7, doc="... unless p_load is this far beyond the edge")
    switch_settle_time: float = param(
        "s", 0.0, 2.0, doc="after a quadrant went live: a load-driven switch needs "
        "switch_settle_margin this long (and while a force switch is under way)")
    switch_settle_margin: float = param(
        "Pa", 0.0, 1e7, doc="p_load beyond the edge for a switch while settling")

    def validate(self) -> None:
        if not self.ext_enter_q2 < self.ext_return_q1:
            raise ParamError(
                "key 'quadrant.ext_return_q1' [Pa]: expected value > quadrant.ext_enter_q2 = "
                f"{self.ext_enter_q2}, but got {self.ext_return_q1}"
            )
        if not self.ret_return_q3 < self.ret_enter_q4:
            raise ParamError(
                "key 'quadrant.ret_enter_q4' [Pa]: expected value > quadrant.ret_return_q3 = "
                f"{self.ret_return_q3}, but got {self.ret_enter_q4}"
            )


@dataclass(frozen=True)
class SyncParams:
    """Valve/motor synchroniser: timed phases of a quadrant switch."""

    rest_transitions: tuple[str, ...] = param(
        "-", doc="switches with a rest at v = 0 while the valve set changes"
    )
    loaded_dp: float = param("Pa", 0.0, 1e8, doc="chamber above its pump port by this: loaded")
    prepress_tolerance: float = param("Pa", 1e3, 1e7, doc="port within this of the chamber: ready")
    prepress_gain: float = param("rad/(s*Pa)", 0.0, 1.0, doc="speed per pressure error")
    prepress_ki: float = param("rad/(s^2*Pa)", 0.0, 1.0, doc="integral of the same")
    prepress_min_speed: float = param("rad/s", 0.0, 500.0, doc="at least this outside tolerance")
    prepress_timeout: float = param("s", 0.01, 5.0, doc="not ready by then: HOLD")
    peak_time: float = param("s", 0.0, 1.0, doc="peak current after an LH open command")
    open_time: float = param("s", 0.0, 1.0, doc="wait after the peak before the mode is live")
    rest_time: float = param("s", 0.0, 1.0, doc="shortest rest at v = 0 of a rest reversal")
    preset_time: float = param("s", 0.0, 1.0, doc="outflow valve to the new opening")
    diff_margin: float = param("s", 0.0, 0.5, doc="added to the Diff switch time")
    close_time: float = param("s", 0.0, 2.0, doc="LH valves closing before IDLE")
    anticipate_velocity: float = param("m/s", 0.0, 1.0, doc="pre-open unloaded inflow valve below")
    speed_lead_offset: tuple[float, float, float, float] = param(
        "s", -0.2, 0.2, doc="speed lead of a Diff swap = offset + gain * the drive's speed-ramp "
        "time, per switch Q1>Q2, Q2>Q1, Q3>Q4, Q4>Q3 (eha_ctrl.speed_lead)")
    speed_lead_gain: tuple[float, float, float, float] = param(
        "-", -10.0, 10.0, doc="the ramp time's factor, per switch as speed_lead_offset")
    valve_lead: float = param("s", 0.0, 0.2, doc="spool-lag lead on FIELD/PRESET moves (0: off)")
    valve_lead_filter: float = param("s", 1e-4, 0.2, doc="its filter time constant")
    speed_early: tuple[str, ...] = param(
        "-", doc="force switches whose pump speed changes at once (not before the make)")
    rundown_time: float = param(
        "s", 0.0, 2.0, default=0.0,
        doc="stop: after close_time the make-up runs down over this (0: at once)")

    def rests(self, a: Quadrant, b: Quadrant) -> bool:
        """Whether the switch a -> b rests at v = 0 (standstill starts always rest)."""
        return a == Quadrant.NONE or f"Q{int(a)}>Q{int(b)}" in self.rest_transitions

    def validate(self) -> None:
        for key in ("rest_transitions", "speed_early"):
            for t in getattr(self, key):
                if t not in TRANSITIONS:
                    raise ParamError(
                        f"key 'sync.{key}' [-]: expected entries like 'Q1>Q4', but got {t!r}"
                    )


@dataclass(frozen=True)
class ThrottleParams:
    """Active throttling of the outflow LH valve in Q1/Q3 near the boundary."""

    inflow_margin: float = param("Pa", 0.0, 1e7, doc="inflow chamber kept this above p_acc")
    dp_min: float = param("Pa", 0.0, 1e7, doc="smallest throttle pressure drop set-point")
    dp_max: float = param("Pa", 1e4, 1e8, doc="largest throttle pressure drop set-point")
    kp: float = param("-", 0.0, 100.0, doc="drop per inflow-chamber pressure error")
    ki: float = param("1/s", 0.0, 1e4)
    i_min: float = param("A", 0.0, 5.0, doc="lowest metering current")
    dp_floor: float = param("Pa", 1e2, 1e7, doc="field: smallest dp used")
    load_filter_time: float = param("s", 1e-3, 10.0, doc="p_load filter of the set-point")
    release_time: float = param("s", 0.0, 10.0, doc="no need this long: fully open")
    flow_ref: float = param("m^3/s", 1e-7, 1.0, doc="full PI gain from this flow, half below half")


@dataclass(frozen=True)
class SpeedParams:
    """Motor speed synchronisation."""

    pressure_feedback: float = param("m^3/(s*Pa)", 0.0, 1e-8, doc="flow per Pa of HP p_load")
    feedback_time: float = param("s", 1e-4, 10.0, doc="high-pass time constant")
    torque_reserve: float = param("N*m", 0.0, 1000.0, doc="above the pressure torque")
    torque_min: float = param("N*m", 0.0, 1000.0, doc="lowest torque limit")
    p_max: float = param("Pa", 1e5, 1e8, doc="pump dp the torque limit allows")
    power_margin: float = param("-", 0.1, 1.0, doc="fraction of the power limit planned")
    accel_limit: float = param("m/s^2", 0.01, 100.0, doc="velocity command rate (catch-up)")
    lead_time: float = param("s", 0.0, 0.5, doc="drive-lag lead on the speed command (0: off)")
    lead_filter: float = param("s", 1e-4, 0.5, doc="its filter time constant")
    leak_adapt_time: float = param(
        "s", 0.0, 100.0, doc="time constant of the online leakage estimate (0: nominal)")
    leak_prepress_time: float = param(
        "s", 1e-3, 100.0, doc="... its time constant in a pre-pressurisation")
    leak_min_dp: float = param("Pa", 0.0, 1e8, doc="the estimate learns at |pump dp| above")
    leak_min_velocity: float = param("m/s", 0.0, 1.0, doc="... and |rod velocity| above")
    leak_settle_time: float = param("s", 0.0, 10.0, doc="... this long into a steady quadrant")
    leak_range: tuple[float, float] = param(
        "-", 0.0, 100.0, doc="the estimate stays within these multiples of "
        "actuator.pump_leakage")


@dataclass(frozen=True)
class PositionParams:
    """Outer position PI (load cycles)."""

    kp: float = param("1/s")
    ki: float = param("1/s^2")
    v_max_extend: float = param("m/s", 0.0, 10.0)
    v_max_retract: float = param("m/s", 0.0, 10.0)


@dataclass(frozen=True)
class SupervisorParams:
    """Limits, watchdog and fault reactions."""

    p_max: float = param("Pa", 1e5, 1e8, doc="any pressure above: fault")
    p_max_time: float = param("s", 0.0, 1.0, doc="debounce")
    p_acc_min: float = param("Pa", 0.0, 1e7, doc="accumulator absolute minimum")
    p_acc_max: float = param("Pa", 1e4, 1e8, doc="accumulator absolute maximum")
    p_acc_time: float = param("s", 0.0, 5.0, doc="debounce")
    t_oil_max: float = param("K", 250.0, 450.0, doc="oil temperature limit (if measured)")
    x_min: float = param("m", 0.0, 5.0, doc="no retracting below")
    x_max: float = param("m", 0.0, 5.0, doc="no extending above")
    x_slow: float = param("m", 0.0, 1.0, doc="velocity ramps to 0 over this before a limit")
    age_pressure: float = param("s", 1e-4, 10.0, doc="older: absent")
    age_position: float = param("s", 1e-4, 10.0)
    age_drive: float = param("s", 1e-4, 10.0)
    age_valves: float = param("s", 1e-4, 10.0)
    age_request: float = param("s", 1e-4, 10.0)
    frozen_time: float = param("s", 1e-3, 10.0,
                               doc="all pressures of a live stream bit-identical this long: frozen")
    dp_open_max: float = param("Pa", 1e5, 1e8,
                               doc="chamber-port difference an open LH valve cannot carry")
    dp_open_time: float = param("s", 0.0, 1.0, doc="debounce of that contradiction")
    lh_open_time: float = param("s", 0.0, 1.0,
                                doc="an LH valve commanded open this long is taken as open")
    v_fill: float = param("m/s", 1e-4, 1.0,
                          doc="a chamber expanding faster is being fed from its port")
    v_filter: float = param("s", 1e-4, 1.0,
                            doc="time constant of the rod velocity and pressure rate estimates")
    dp_fall: float = param("Pa/s", 1e5, 1e10,
                           doc="a chamber whose pressure falls faster expands by decompression")


@dataclass(frozen=True)
class ControllerParams:
    period: float = param("s", 1e-4, 0.1, doc="control period")
    actuator: Actuator = param("-")
    quadrant: QuadrantParams = param("-")
    sync: SyncParams = param("-")
    throttle: ThrottleParams = param("-")
    speed: SpeedParams = param("-")
    position: PositionParams = param("-")
    supervisor: SupervisorParams = param("-")

    @cached_property
    def torque_cap(self) -> float:
        """Highest torque limit the speed sync gives the drive [N*m]: the pump torque at
        speed.p_max plus the reserve, never above the drive's peak torque."""
        a, sp = self.actuator, self.speed
        t_pmax = a.disp_rad * sp.p_max + a.pump_friction_torque + a.pump_pressure_torque * sp.p_max
        return min(a.peak_torque, t_pmax + sp.torque_reserve)


def default_params_path() -> Path:
    """The reference controller parameters shipped with the package."""
    return Path(str(resources.files("eha_ctrl") / "data" / "controller.toml"))


def load_params(path: str | os.PathLike[str] | None = None) -> ControllerParams:
    """Load and validate a controller parameter file (the reference set if None)."""
    return load_toml(ControllerParams, path if path is not None else default_params_path())
