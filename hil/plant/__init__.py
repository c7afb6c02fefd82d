"""The simulated rig: EHA hydraulics and mechanics, drives, HiL load rig, sensors.

>>> from hil.plant import Plant, Command
>>> plant = Plant(x0=0.1, force0=-10e3)
>>> m = plant.step(Command(speed=0.0, enable=True).to_array())
>>> round(plant.pressure("p_pist") / 1e5)   # holds -10 kN on the piston side
34
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from eha_ctrl.errors import ParamError, SimulationError
from eha_ctrl.types import HOLD_TORQUE_LIMIT
from firmware_model import slots as L
from hil.plant.devices import NAUX_ALL
from hil.plant.integrator import NWORK
from hil.plant.pack import MODE_DRIVES, MODE_REPLAY, MODE_RIG, pack
from hil.plant.params import RigParams, load_rig
from hil.plant.period import (
    B_ALG,
    B_AUX,
    B_ENERGY,
    B_MEAS,
    B_P,
    B_WORK,
    B_Y,
    NBUF,
    advance_buffer,
    run_profile,
)
from hil.plant.sensors import noise_state
from hil.plant.state import pressures, stored_energy

__all__ = ["Command", "InitialConditions", "Plant", "Trace", "L"]


@dataclass(frozen=True)
class Command:
    """What the controller (through the drives) and the rig runner ask of the plant."""

    speed: float = 0.0  # motor speed request [rad/s]
    enable: bool = False  # inverter enable
    torque_limit: float = HOLD_TORQUE_LIMIT  # [N*m]
    i_lh_pist: float = 0.0  # [A]
    i_lh_rod: float = 0.0  # [A]
    diff_pist: bool = False
    diff_rod: bool = False
    force: float = 0.0  # rig force set-point [N], + = pulling the rod out
    valid: bool = True  # a fresh command reached the inverter this period
    valid_valves: bool | None = None  # ... the valve driver (None: same as ``valid``)
    fault: int = 0  # injected device faults (bits layout.FAULT_*)

    def to_array(self) -> np.ndarray:
        a = np.zeros(L.NC)
        a[L.C_SPEED] = self.speed
        a[L.C_ENABLE] = float(self.enable)
        a[L.C_TORQUE_LIMIT] = self.torque_limit
        a[L.C_I_LHP] = self.i_lh_pist
        a[L.C_I_LHR] = self.i_lh_rod
        a[L.C_DIFF_PIST] = float(self.diff_pist)
        a[L.C_DIFF_ROD] = float(self.diff_rod)
        a[L.C_FORCE] = self.force
        a[L.C_VALID] = float(self.valid)
        a[L.C_VALID_VALVES] = float(self.valid if self.valid_valves is None else self.valid_valves)
        a[L.C_FAULT] = float(self.fault)
        return a


@dataclass(frozen=True)
class InitialConditions:
    """Start at rest, load-holding valves closed, load held by the trapped chamber."""

    x0: float = 0.05  # rod position [m]
    force0: float = 0.0  # rig force [N], + = pulling
    p_acc0: float = 3.0e5  # accumulator pressure [Pa abs]


def _oil_for(p_abs: float, volume: float, rig: RigParams) -> float:
    """Oil volume [m^3 at reference pressure] that gives p_abs in ``volume``."""
    o = rig.oil
    lr = (p_abs - o.reference_pressure) / o.bulk_modulus
    if o.air_fraction > 0.0:
        lr += o.air_fraction * (1.0 - (o.reference_pressure / p_abs) ** (1.0 / o.air_polytropic))
    return volume * math.exp(lr)


def initial_state(rig: RigParams, ic: InitialConditions) -> tuple[np.ndarray, np.ndarray]:
    """(y, aux) of a plant at rest in static equilibrium."""
    c, acc, r = rig.cylinder, rig.accumulator, rig.rig
    if not 0.0 <= ic.x0 <= c.stroke:
        raise ParamError(
            f"initial x0 [m]: expected 0 <= value <= {c.stroke}, but got {ic.x0}"
        )
    p0 = rig.gas_precharge
    if not p0 <= ic.p_acc0 <= acc.max_pressure:
        raise ParamError(
            f"initial p_acc0 [Pa]: expected {p0:.0f} <= value <= {acc.max_pressure}, "
            f"but got {ic.p_acc0}"
        )
    ap, aa = c.area_piston, c.area_annulus
    f = ic.force0
    p_rod = ic.p_acc0
    p_pist = (p_rod * aa - f) / ap
    if p_pist < ic.p_acc0:
        p_pist = ic.p_acc0
        p_rod = (p_pist * ap + f) / aa
    y = np.zeros(L.NY)
    y[L.X] = ic.x0
    vp = c.dead_volume + ap * ic.x0
    vr = c.dead_volume + aa * (c.stroke - ic.x0)
    y[L.OIL_PIST] = _oil_for(p_pist, vp, rig)
    y[L.OIL_ROD] = _oil_for(p_rod, vr, rig)
    y[L.OIL_A] = _oil_for(ic.p_acc0, rig.pump.port_volume, rig)
    y[L.OIL_B] = _oil_for(ic.p_acc0, rig.pump.port_volume, rig)
    y[L.OIL_LP] = rig.accumulator_oil(ic.p_acc0)
    xl = ic.x0 + 0.5 * (r.load_stroke - c.stroke)
    v1 = r.load_dead_volume + r.area_piston * xl
    v2 = r.load_dead_volume + r.area_annulus * (r.load_stroke - xl)
    p2 = 0.5 * r.supply_pressure
    p1 = (f + p2 * r.area_annulus) / r.area_piston
    if not r.tank_pressure < p1 < r.supply_pressure:
        raise ParamError(
            f"initial force0 [N]: the rig cannot hold {f} N at supply pressure "
            f"{r.supply_pressure:.0f} Pa"
        )
    y[L.OIL_L1] = v1 * math.exp((p1 - rig.oil.reference_pressure) / rig.oil.bulk_modulus)
    y[L.OIL_L2] = v2 * math.exp((p2 - rig.oil.reference_pressure) / rig.oil.bulk_modulus)
    aux = np.zeros(NAUX_ALL)
    aux[L.F_LC] = f
    return y, aux


@dataclass
class Trace:
    """Everything recorded over a run, one row per control period."""

    period: float
    t: np.ndarray  # end time of each period [s]
    meas: np.ndarray  # (n, NM) sensor outputs
    alg: np.ndarray  # (n, NALG) true algebraic outputs
    y: np.ndarray  # (n, NY) true implicit state
    aux: np.ndarray  # (n, NAUX) true auxiliary state
    energy: np.ndarray  # (NPOW,) energies [J] at the end
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def channel(self, name: str) -> np.ndarray:
        """A measured channel by name (see ``layout.MEAS_NAMES``)."""
        try:
            return self.meas[:, L.MEAS_NAMES.index(name)]
        except ValueError:
            raise KeyError(f"unknown channel {name!r}; expected one of {L.MEAS_NAMES}") from None

    @property
    def x(self) -> np.ndarray:
        return self.y[:, L.X]

    @property
    def v(self) -> np.ndarray:
        return self.y[:, L.V]


class Plant:
    """The simulated rig, advanced one control period at a time.

    Parameters
    ----------
    rig:
        Rig parameters (the reference rig if omitted).
    period:
        Control period [s]; commands are held constant over it.
    initial:
        Initial conditions (rest, valves closed).
    seed:
        Seed of the sensor noise (each plant has its own generator).
    mode:
        ``"rig"`` simulates the drives and the HiL load rig from commands;
        ``"replay"`` takes measured inputs instead (the columns of the command
        array then hold: C_SPEED measured motor speed [rad/s], C_I_LHP/C_I_LHR
        measured coil currents [A], C_DIFF_* valve states, C_FORCE measured
        load-cell force [N]) and predicts pressures, position and velocity;
        ``"drives"`` simulates the drives (inverter speed loop, valve driver, coils and
        spools) from their commands, as ``"rig"`` does, but takes the measured load-cell
        force [N] in C_FORCE instead of simulating the load rig (it predicts the motor
        speed too).
    """

    def __init__(
        self,
        rig: RigParams | None = None,
        *,
        period: float = 1e-3,
        initial: InitialConditions | None = None,
        seed: int = 0,
        mode: str = "rig",
        **ic: float,
    ) -> None:
        self.rig = rig if rig is not None else load_rig()
        if not 1e-5 <= period <= 0.1:
            raise ParamError(f"period [s]: expected 1e-5 <= value <= 0.1, but got {period}")
        if initial is not None and ic:
            raise TypeError("give either initial= or x0=/force0=/p_acc0=, not both")
        unknown = set(ic) - {"x0", "force0", "p_acc0"}
        if unknown:
            raise TypeError(f"unexpected keyword arguments {sorted(unknown)}")
        self.initial = initial if initial is not None else InitialConditions(**ic)
        self.period = float(period)
        modes = {"rig": MODE_RIG, "replay": MODE_REPLAY, "drives": MODE_DRIVES}
        if mode not in modes:
            raise ParamError(f"mode: expected one of {sorted(modes)}, but got {mode!r}")
        self.mode = mode
        # the arrays the compiled step works on: views of one buffer (hil.plant.period.B_*)
        self._buf = np.zeros(NBUF)
        buf = self._buf
        self.params = buf[B_P : B_WORK]
        self.params[:] = pack(self.rig, modes[mode])
        self.y, self.aux = buf[B_Y : B_AUX], buf[B_AUX : B_ENERGY]
        y0, aux0 = initial_state(self.rig, self.initial)
        self.y[:], self.aux[:] = y0, aux0
        self.aux[L.REPLAY_F_PREV] = self.initial.force0
        self.energy = buf[B_ENERGY : B_MEAS]
        self.energy0 = 0.0
        self.rng = noise_state(seed)
        self.meas = buf[B_MEAS : B_ALG]
        self.alg = buf[B_ALG : B_P]
        self._work = buf[B_WORK :].reshape(NWORK, L.NY)
        #: Newton iterations the last :meth:`step` needed (all stages of all substeps)
        self.last_newton_iterations = 0
        self.time = 0.0
        self.energy0 = float(stored_energy(self.y, self.params))

    def step(self, cmd: np.ndarray) -> np.ndarray:
        """Advance one period under command array ``cmd`` (see ``layout.C_*``).

        Returns the sensor array (see ``layout.M_*``); a view valid until the next step.
        """
        it = advance_buffer(self._buf, cmd, self.period, self.rng)
        if it < 0:
            raise SimulationError(
                f"plant integrator failed at t = {self.time:.4f} s: expected a converged "
                f"Newton iteration, but it stalled (state {self.y.tolist()})"
            )
        self.last_newton_iterations = it
        self.time += self.period
        return self.meas

    def run(self, cmds: np.ndarray) -> Trace:
        """Run an open-loop command profile (n, NC) entirely in compiled code."""
        cmds = np.ascontiguousarray(cmds, dtype=np.float64)
        if cmds.ndim != 2 or cmds.shape[1] != L.NC:
            raise ValueError(f"cmds: expected shape (n, {L.NC}), but got {cmds.shape}")
        n = cmds.shape[0]
        meas = np.zeros((n, L.NM))
        alg = np.zeros((n, L.NALG))
        ys = np.zeros((n, L.NY))
        auxs = np.zeros((n, L.NAUX))
        done = run_profile(self.y, self.aux, self.energy, cmds, self.params, self.period,
                           self.rng, meas, alg, ys, auxs, self._work)
        t = self.time + self.period * np.arange(1, n + 1)
        self.time += done * self.period
        if done < n:
            raise SimulationError(
                f"plant integrator failed at t = {self.time:.4f} s (period {done} of {n}): "
                "expected a converged Newton iteration, but it stalled"
            )
        if n:
            self.meas[:] = meas[-1]
            self.alg[:] = alg[-1]
        return Trace(self.period, t, meas, alg, ys, auxs, self.energy.copy())

    # ------------------------------------------------------------------ inspection
    def pressure(self, name: str) -> float:
        """True absolute pressure [Pa] of p_pist, p_rod, p_A, p_B, p_acc, p_L1, p_L2."""
        out = np.zeros(L.NALG)
        pressures(self.y, self.params, out)
        idx = {"p_pist": L.A_P_PIST, "p_rod": L.A_P_ROD, "p_A": L.A_P_A, "p_B": L.A_P_B,
               "p_acc": L.A_P_LP, "p_L1": L.A_P_L1, "p_L2": L.A_P_L2}
        try:
            return float(out[idx[name]])
        except KeyError:
            raise KeyError(f"unknown pressure {name!r}; expected one of {sorted(idx)}") from None

    def stored_energy(self) -> float:
        """Energy stored in the plant now [J] (kinetic, gas, compression, end stops)."""
        return float(stored_energy(self.y, self.params))

    def total_oil(self) -> float:
        """Oil in the closed EHA circuit [m^3 at reference pressure]; conserved."""
        y = self.y
        return float(y[L.OIL_PIST] + y[L.OIL_ROD] + y[L.OIL_A] + y[L.OIL_B] + y[L.OIL_LP])

    def energies(self) -> dict[str, float]:
        """Integrated powers [J] since the start, by name (losses >= 0)."""
        return {n: float(e) for n, e in zip(L.POWER_NAMES, self.energy, strict=True)}
