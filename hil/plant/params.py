"""Parameters of the simulated rig (PHYSICS.md), SI units throughout.

The reference rig ships as ``hil/data/rig.toml``; a user copies it and edits it
for their own rig. :func:`load_rig` validates it (see :mod:`eha_ctrl.paramfile`).
Derived quantities (areas, flow coefficients) are properties, computed from the
rated figures a data sheet gives, so that the file stays in data-sheet terms.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import load_toml, param
from eha_ctrl.units import annulus_area, piston_area


def orifice_k(rated_flow: float, rated_dp: float) -> float:
    """Turbulent orifice coefficient k = Q/sqrt(dp) [m^3/(s*sqrt(Pa))] of a valve passing
    ``rated_flow`` [m^3/s] at ``rated_dp`` [Pa], fully open."""
    return rated_flow / math.sqrt(rated_dp)


@dataclass(frozen=True)
class Cylinder:
    bore: float = param("m", 0.005, 0.5, doc="piston diameter")
    rod: float = param("m", 0.002, 0.45, doc="rod diameter")
    stroke: float = param("m", 0.01, 5.0, doc="usable stroke")
    dead_volume: float = param("m^3", 1e-6, 0.05, doc="per chamber, incl. hose")
    piston_mass: float = param("kg", 0.0, 1000.0, doc="piston + rod, moves with the crossbeam")
    leakage: float = param("m^3/(s*Pa)", 0.0, 1e-9, doc="internal piston-seal leakage, laminar")
    stop_stiffness: float = param("N/m", 1e6, 1e11, doc="end-stop contact stiffness")
    stop_damping: float = param("N*s/m", 0.0, 1e8, doc="end-stop contact damping")
    force_offset: float = param("N", -1e5, 1e5, doc="constant external force opposing +x")
    hose_c1: float = param("Pa/(m^3/s)^1.75", 0.0, 1e18,
                           doc="pipe loss valve block -> chamber, c1*|q|^1.75")
    hose_c2: float = param("Pa/(m^3/s)^2", 0.0, 1e20,
                           doc="pipe loss valve block -> chamber, c2*q^2")

    @property
    def area_piston(self) -> float:
        return piston_area(self.bore)

    @property
    def area_annulus(self) -> float:
        return annulus_area(self.bore, self.rod)

    @property
    def alpha(self) -> float:
        return self.area_annulus / self.area_piston

    def validate(self) -> None:
        if self.rod >= self.bore:
            raise ParamError(
                f"key 'cylinder.rod' [m]: expected value < cylinder.bore = {self.bore}, "
                f"but got {self.rod}"
            )


@dataclass(frozen=True)
class Friction:
    """Cylinder seal friction: Coulomb (per direction), Stribeck, viscous."""

    coulomb_pos: float = param("N", 0.0, 1e5, doc="Coulomb force while extending")
    coulomb_neg: float = param("N", 0.0, 1e5, doc="Coulomb force while retracting")
    stribeck: float = param("N", 0.0, 1e5, doc="static excess over Coulomb (breakaway - Coulomb)")
    stribeck_velocity: float = param("m/s", 1e-5, 1.0, doc="Stribeck velocity")
    viscous: float = param("N*s/m", 0.0, 1e6, doc="viscous coefficient")
    smoothing_velocity: float = param("m/s", 1e-6, 0.1, doc="tanh regularisation of sign(v)")


@dataclass(frozen=True)
class Pump:
    displacement: float = param("m^3/rev", 1e-7, 1e-3)
    max_speed: float = param("rpm", 100.0, 30000.0)
    leakage: float = param("m^3/(s*Pa)", 0.0, 1e-9, doc="internal A<->B leakage, laminar")
    leakage_external: float = param("m^3/(s*Pa)", 0.0, 1e-9, doc="case drain to low-pressure side")
    friction_torque: float = param("N*m", 0.0, 100.0, doc="Coulomb friction torque")
    viscous_torque: float = param("N*m*s/rad", 0.0, 1.0, doc="viscous friction")
    pressure_torque: float = param("N*m/Pa", 0.0, 1e-5, doc="friction torque per |dp|")
    port_volume: float = param("m^3", 1e-7, 0.01, doc="each port up to the valves")
    min_inlet_pressure: float = param("Pa", 0.0, 1e6, doc="absolute, for cavitation-free running")
    shaft_seal_max: float = param("Pa", 1e5, 1e7, doc="low-side limit of the shaft seal")


@dataclass(frozen=True)
class Inverter:
    """PMSM + inverter: speed loop, limits and loss model (the drive firmware)."""

    dc_voltage: float = param("V", 12.0, 1000.0)
    max_speed: float = param("rpm", 100.0, 30000.0)
    peak_torque: float = param("N*m", 0.1, 1000.0)
    power_limit: float = param("W", 10.0, 1e6, doc="software limit of mechanical power")
    inertia: float = param("kg*m^2", 1e-6, 10.0, doc="rotor + pump")
    speed_kp: float = param("N*m*s/rad", 1e-5, 100.0)
    speed_ki: float = param("N*m/rad", 0.0, 1e5)
    torque_time_constant: float = param("s", 0.0, 0.05, doc="current loop, first order")
    loss_copper: float = param("W/(N*m)^2", 0.0, 100.0, doc="loss = k*T^2")
    loss_speed: float = param("W*s/rad", 0.0, 10.0, doc="loss = k*|w|")
    loss_idle: float = param("W", 0.0, 1000.0, doc="constant while enabled")
    command_timeout: float = param("s", 1e-3, 10.0, doc="no command for this long -> stop")
    speed_lag: float = param("s", 0.0, 1.0, doc="first-order filter on the speed request")


@dataclass(frozen=True)
class LoadHoldingValve:
    rated_flow: float = param("m^3/s", 1e-6, 0.1, doc="fully open")
    rated_dp: float = param("Pa", 1e3, 1e7, doc="at rated_flow")
    current_crack: float = param("A", 0.0, 5.0, doc="opening starts")
    current_full: float = param("A", 0.01, 5.0, doc="fully open")
    current_max: float = param("A", 0.01, 10.0, doc="peak current")
    time_constant: float = param("s", 1e-4, 1.0, doc="spool lag")
    coil_time_constant: float = param("s", 1e-5, 0.1, doc="driver current loop")
    leakage: float = param("m^3/(s*Pa)", 0.0, 1e-12, doc="closed poppet, laminar")
    dead_time: float = param("s", 0.0, 0.12, doc="command to coil, all valves (driver latency)")

    @property
    def k_flow(self) -> float:
        return orifice_k(self.rated_flow, self.rated_dp)

    def validate(self) -> None:
        if not self.current_crack < self.current_full <= self.current_max:
            raise ParamError(
                "key 'lh_valve.current_full' [A]: expected current_crack < current_full <= "
                f"current_max, but got {self.current_crack}, {self.current_full}, "
                f"{self.current_max}"
            )


@dataclass(frozen=True)
class DiffValve:
    rated_flow: float = param("m^3/s", 1e-6, 0.1)
    rated_dp: float = param("Pa", 1e3, 1e7)
    switch_time: float = param("s", 1e-3, 1.0, doc="closed to open, linear")
    leakage: float = param("m^3/(s*Pa)", 0.0, 1e-12, doc="closed, laminar")

    @property
    def k_flow(self) -> float:
        return orifice_k(self.rated_flow, self.rated_dp)


@dataclass(frozen=True)
class CheckValve:
    cracking: float = param("Pa", 0.0, 1e6)
    full_open_dp: float = param("Pa", 1e2, 1e7, doc="above cracking, fully open")
    rated_flow: float = param("m^3/s", 1e-6, 0.1, doc="fully open, at rated_dp")
    rated_dp: float = param("Pa", 1e3, 1e7)

    @property
    def k_flow(self) -> float:
        return orifice_k(self.rated_flow, self.rated_dp)


@dataclass(frozen=True)
class Relief:
    setting: float = param("Pa", 1e6, 1e8, doc="cracking, relative to low-pressure side")
    gradient: float = param("m^3/(s*Pa)", 1e-12, 1e-6, doc="flow per Pa above setting")


@dataclass(frozen=True)
class Accumulator:
    gas_volume: float = param("m^3", 1e-5, 1.0)
    precharge: float = param("Pa", 1e4, 1e7, doc="absolute, at precharge_temperature")
    precharge_temperature: float = param("K", 200.0, 400.0)
    polytropic: float = param("-", 1.0, 1.67, doc="1 isothermal ... 1.4 adiabatic")
    line_volume: float = param("m^3", 1e-7, 0.01, doc="oil volume of the low-pressure lines")
    min_pressure: float = param("Pa", 0.0, 1e7, doc="absolute, operating limit")
    max_pressure: float = param("Pa", 1e4, 1e8, doc="absolute, operating limit")


@dataclass(frozen=True)
class Oil:
    density: float = param("kg/m^3", 600.0, 1200.0)
    bulk_modulus: float = param("Pa", 1e7, 1e10, doc="effective, incl. hoses")
    air_fraction: float = param("-", 0.0, 0.2, doc="entrained free air at reference pressure")
    air_polytropic: float = param("-", 1.0, 1.67)
    reference_pressure: float = param("Pa", 1e4, 1e6, doc="absolute")
    temperature: float = param("K", 230.0, 400.0)
    vapour_pressure: float = param("Pa", 1.0, 1e5, doc="absolute")
    cavitation_pressure: float = param(
        "Pa", 1e2, 2e5, doc="below this the liquid law blends to vapour"
    )
    laminar_dp: float = param("Pa", 1.0, 1e5, doc="orifice regularisation width")


@dataclass(frozen=True)
class Rig:
    """HiL load rig: crossbeam, two load cylinders acting as one, servovalve."""

    moving_mass: float = param("kg", 1.0, 1e5, doc="crossbeam + load-cylinder rods")
    load_bore: float = param("m", 0.01, 0.5, doc="per load cylinder")
    load_rod: float = param("m", 0.005, 0.45)
    load_count: int = param("-", 1, 8)
    load_stroke: float = param("m", 0.01, 5.0)
    load_dead_volume: float = param("m^3", 1e-6, 0.05, doc="per chamber (both cylinders)")
    load_coulomb: float = param("N", 0.0, 1e5)
    load_viscous: float = param("N*s/m", 0.0, 1e6)
    supply_pressure: float = param("Pa", 1e6, 5e7, doc="absolute")
    tank_pressure: float = param("Pa", 1e4, 1e6, doc="absolute")
    sv_rated_flow: float = param("m^3/s", 1e-5, 0.1)
    sv_rated_dp: float = param("Pa", 1e5, 3e7, doc="total, both lands")
    sv_frequency: float = param("Hz", 1.0, 1000.0)
    sv_damping: float = param("-", 0.1, 2.0)
    sv_leakage: float = param("m^3/(s*Pa)", 0.0, 1e-9, doc="centre leakage per land")
    fc_kp: float = param("1/N", 0.0, 1.0, doc="force PID, valve opening per N")
    fc_ki: float = param("1/(N*s)", 0.0, 100.0)
    fc_kd: float = param("s/N", 0.0, 1.0)
    fc_derivative_tau: float = param("s", 1e-5, 1.0)
    fc_feedforward: float = param("-", 0.0, 2.0, doc="gain on the predicted-velocity feed-forward")
    compliance: float = param(
        "m/N", 0.0, 1e-5, default=0.0,
        doc="coupling between EHA rod and crossbeam (load cell, clevis), quasi-static: the "
        "position sensor on the crossbeam reads the rod position + compliance * load-cell "
        "force (0 = rigid)",
    )

    @property
    def area_piston(self) -> float:
        return self.load_count * math.pi / 4.0 * self.load_bore**2

    @property
    def area_annulus(self) -> float:
        return self.load_count * math.pi / 4.0 * (self.load_bore**2 - self.load_rod**2)

    @property
    def sv_k(self) -> float:
        return orifice_k(self.sv_rated_flow, self.sv_rated_dp / 2.0)


@dataclass(frozen=True)
class Sensors:
    pressure_range: float = param("Pa", 1e5, 1e9, doc="full scale, absolute")
    pressure_noise: float = param("Pa", 0.0, 1e6, doc="standard deviation")
    pressure_resolution: float = param("Pa", 0.0, 1e6)
    position_range: float = param("m", 0.01, 10.0)
    position_noise: float = param("m", 0.0, 1e-2)
    position_resolution: float = param("m", 0.0, 1e-2)
    force_range: float = param("N", 1.0, 1e7)
    force_noise: float = param("N", 0.0, 1e4)
    force_resolution: float = param("N", 0.0, 1e3)
    speed_resolution: float = param("rpm", 0.0, 100.0)
    torque_resolution: float = param("N*m", 0.0, 10.0)
    pressure_bandwidth: float = param(
        "Hz", 0.0, 1e6, default=0.0,
        doc="first-order bandwidth of the pressure transmitters (data sheet), 0 = ideal")


@dataclass(frozen=True)
class Solver:
    device_slots: int = param("-", 1, 64, doc="drive and rig controller updates per control period")
    substeps: int = param("-", 1, 64, doc="implicit SDIRK2 steps per device slot")
    newton_tol: float = param(
        "-", 1e-6, 1e3,
        doc="estimated distance to the Newton solution (contraction-rate estimate times the "
        "last correction), in units of the state scales (10 Pa per volume)"
    )
    newton_max_iter: int = param("-", 2, 50)
    jacobian_reuse: float = param(
        "-", 0.0, 100.0,
        doc="keep the Newton matrix while the last period used at most this many "
        "iterations per substep (0: a fresh Jacobian every period)",
    )


@dataclass(frozen=True)
class RigParams:
    cylinder: Cylinder
    friction: Friction
    pump: Pump
    inverter: Inverter
    lh_valve: LoadHoldingValve
    diff_valve: DiffValve
    check_valve: CheckValve
    pump_check_valve: CheckValve
    relief: Relief
    accumulator: Accumulator
    oil: Oil
    rig: Rig
    sensors: Sensors
    solver: Solver

    @property
    def gas_precharge(self) -> float:
        """Accumulator precharge [Pa abs] at the oil temperature (the gas warmed isochorically)."""
        acc = self.accumulator
        return acc.precharge * self.oil.temperature / acc.precharge_temperature

    def accumulator_oil(self, p_acc: float) -> float:
        """Oil [m^3] the accumulator holds above its precharge at pressure ``p_acc`` [Pa abs]
        after a polytropic compression from the precharge (the plant's initial state); 0 at
        or below the precharge (empty)."""
        acc = self.accumulator
        p0 = self.gas_precharge
        if not p_acc > p0:
            return 0.0
        return acc.gas_volume - acc.gas_volume * (p0 / p_acc) ** (1.0 / acc.polytropic)


def default_rig_path() -> Path:
    """The reference rig's parameter file shipped with the package."""
    return Path(str(resources.files("hil") / "data" / "rig.toml"))


def load_rig(path: str | os.PathLike[str] | None = None) -> RigParams:
    """Load and validate a rig parameter file (the reference rig when ``path`` is None)."""
    return load_toml(RigParams, path if path is not None else default_rig_path())
