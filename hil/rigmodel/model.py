"""The simulated EHA rig (:class:`hil.plant.Plant`) as a diagnosable model.

Two ways to replay a recording (``RigModel.drives``):

``"measured"`` (plant mode ``replay``): inputs are the measured motor speed ``speed``
[rad/s], coil currents ``i_lh_pist``/``i_lh_rod`` [A], Diff valve states
``diff_pist``/``diff_rod`` [-] and load-cell force ``f_lc`` [N]. Outputs: pressures
``p_pist``, ``p_rod``, ``p_A``, ``p_B``, ``p_acc`` [Pa] and rod position ``x`` [m]. The
drives' own dynamics are in the measured inputs already, so the motor speed-loop lag
(``motor_lag``) and the valve driver's latency (``valve_dead_time``, command to coil)
do not apply.

``"commanded"`` (plant mode ``drives``): inputs are the controller's commands
``cmd_speed`` [rad/s], ``cmd_i_lh_pist``/``cmd_i_lh_rod`` [A], ``cmd_diff_pist``/
``cmd_diff_rod`` [-] (names as in ``recordings.drives.CHANNELS``) and the load-cell force;
the inverter's speed loop, the valve driver, coils and spools are simulated, and the
measured motor speed ``speed`` is an output too. ``motor_lag`` (a first-order lag on the
speed request, ``inverter.speed_lag``) and ``valve_dead_time`` (``lh_valve.dead_time``)
apply. The dead time is applied here, as a delay of the valve commands interpolated
between samples, so that the prediction is continuous in it (the plant itself delays
by whole periods).

Effects enter as changes of rig parameters (``SLOT_KEYS``: slot -> dotted key of
``hil/data/rig.toml``; the slot value is added to the rig's value, except
``stribeck_vs`` which replaces the Stribeck velocity when non-zero and the data-sheet
slots of ``RELATIVE_SLOTS``, relative errors that scale their key by 1 + value) or, for the position
sensor, as a correction of the predicted ``x`` (offset, gain error, first-order lag).
``rig_compliance`` (``rig.compliance``) is the coupling between the EHA rod and the
crossbeam, where the position is sensed: the prediction of ``x`` gains compliance times
the measured load-cell force.
The run starts at rest at the rod position the first measured one implies (the sensor
correction and the coupling's deflection taken out), the first force and the initial
accumulator pressure.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar, cast

import numpy as np
from scipy.ndimage import binary_dilation
from scipy.signal import cont2discrete, lfilter, lfiltic

from diagnosis.inputs import EntryPoint, InputSuspect
from diagnosis.model import Param, check_vector
from diagnosis.regimes import MotionThresholds, motion_regimes
from eha_ctrl import paramfile
from eha_ctrl.errors import ParamError, RecordingError, SimulationError
from firmware_model import slots as L
from hil.plant import InitialConditions, Plant, Trace
from hil.plant.laws import pump_torque
from hil.plant.params import RigParams, load_rig
from hil.plant.reference import reference_trace
from recordings import Recording

SLOT_KEYS: dict[str, str] = {
    "coulomb_pos": "friction.coulomb_pos",
    "coulomb_neg": "friction.coulomb_neg",
    "stribeck_peak": "friction.stribeck",
    "stribeck_vs": "friction.stribeck_velocity",
    "viscous": "friction.viscous",
    "mass": "cylinder.piston_mass",
    "force_offset": "cylinder.force_offset",
    "valve_tau": "lh_valve.time_constant",
    "pump_leak": "pump.leakage",
    "cyl_leak": "cylinder.leakage",
    "air_fraction": "oil.air_fraction",
    "check_crack": "check_valve.cracking",
    "pipe_c1": "cylinder.hose_c1",
    "pipe_c2": "cylinder.hose_c2",
    "acc_precharge": "accumulator.precharge",
    "acc_polytropic": "accumulator.polytropic",
    "rig_compliance": "rig.compliance",
}
#: data-sheet values: relative errors, the key becomes value*(1 + slot)
DATA_SHEET_KEYS: dict[str, str] = {
    "lh_rated_flow": "lh_valve.rated_flow",
    "diff_rated_flow": "diff_valve.rated_flow",
    "pump_displacement": "pump.displacement",
    "dead_volume": "cylinder.dead_volume",
    "bulk_modulus": "oil.bulk_modulus",
}
SLOT_KEYS.update(DATA_SHEET_KEYS)
#: slots that scale their key (a relative error of a data-sheet value) instead of adding
RELATIVE_SLOTS = frozenset(DATA_SHEET_KEYS)
#: slots only the commanded replay has (the drive dynamics it simulates)
DRIVE_SLOT_KEYS: dict[str, str] = {
    "valve_dead_time": "lh_valve.dead_time",
    "motor_tau": "inverter.speed_lag",
}
SENSOR_SLOTS = ("sensor_offset", "sensor_gain", "sensor_tau")
#: initial states estimated from the recording, refined in every fit as nuisances
#: (slot -> finite-difference step; see diagnosis.fit.make_problem): an offset [Pa] of
#: the initial accumulator pressure
INITIAL_SLOTS = {"init_p_acc": 1.0e3}
INPUTS = {"speed": "rad/s", "i_lh_pist": "A", "i_lh_rod": "A", "diff_pist": "-",
          "diff_rod": "-", "f_lc": "N"}
COMMANDED_INPUTS = {"cmd_speed": "rad/s", "cmd_i_lh_pist": "A", "cmd_i_lh_rod": "A",
                    "cmd_diff_pist": "-", "cmd_diff_rod": "-", "f_lc": "N"}
OUTPUTS = {"p_pist": "Pa", "p_rod": "Pa", "p_A": "Pa", "p_B": "Pa", "p_acc": "Pa", "x": "m"}
#: channels the replay computes but the fit does not compare: the drive's torque and
#: DC-link current, its response to the speed it follows against the pump's pressures
#: (:meth:`RigModel.respond` predicts the torque, for the selection rule)
RESPONSES = {"torque": "N*m", "i_dc": "A"}
DRIVES = ("measured", "commanded")
# the recorded inputs as suspects (diagnosis.inputs): a gain error, an offset (bound in the
# channel's unit) and a delay of each analogue input, a delay of each on/off valve state;
# a current offset up to a quarter of the LH valves' 1.2 A, about their cracking current
_ANALOGUE = {"speed": 20.0, "i_lh_pist": 0.3, "i_lh_rod": 0.3, "f_lc": 2000.0}
_ON_OFF = ("diff_pist", "diff_rod")
INPUT_SUSPECTS = {**{c: InputSuspect(offset=o) for c, o in _ANALOGUE.items()},
                  **{c: InputSuspect(gain=False) for c in _ON_OFF}}
COMMANDED_SUSPECTS = {("f_lc" if c == "f_lc" else f"cmd_{c}"): s
                      for c, s in INPUT_SUSPECTS.items()}
#: where an unused channel may enter (diagnosis.inputs): a force on the moving mass (the
#: load force input); in the commanded replay also a speed added to the motor's command
#: (the measured speed of the measured replay would already contain it)
ENTRY_POINTS = {"force": EntryPoint("f_lc", 2000.0, "a force on the rod")}
COMMANDED_ENTRY_POINTS = {**ENTRY_POINTS, "speed": EntryPoint(
    "cmd_speed", 20.0, "a speed added to the motor's command")}
# the prediction is the sensors' expected reading: no noise and no quantisation (a
# quantised prediction is a staircase in the effect parameters, which the fit cannot use)
_NOISELESS = {"sensors.pressure_noise": 0.0, "sensors.position_noise": 0.0,
              "sensors.force_noise": 0.0, "sensors.pressure_resolution": 0.0,
              "sensors.position_resolution": 0.0, "sensors.force_resolution": 0.0,
              "sensors.speed_resolution": 0.0}


@dataclass(frozen=True)
class RigRegimeThresholds:
    """Thresholds of the rig's regime classifier."""

    motion: MotionThresholds = field(default_factory=MotionThresholds)
    #: window around a valve switching (current step or Diff valve edge) [s]
    switching_window: float = 0.05
    #: a coil-current change above this per sample counts as switching [A]
    current_step: float = 0.05
    #: piston pressure above this counts as high pressure level [Pa]
    high_pressure: float = 50e5


def rig_regimes(rec: Recording, th: RigRegimeThresholds) -> dict[str, np.ndarray]:
    """Motion regimes plus quadrant, around valve switching and pressure level."""
    out = motion_regimes(rec, "x", th.motion)
    from diagnosis.regimes import velocity_acceleration

    v, _ = velocity_acceleration(rec["x"], rec.dt, th.motion.smooth)
    f = rec["f_lc"]
    out["quadrant 1 (extend, pulled)"] = (v > 0) & (f > 0)
    out["quadrant 2 (retract, pulled)"] = (v < 0) & (f > 0)
    out["quadrant 3 (retract, pushed)"] = (v < 0) & (f < 0)
    out["quadrant 4 (extend, pushed)"] = (v > 0) & (f < 0)
    sw = np.zeros(rec.n, dtype=bool)
    for name in ("i_lh_pist", "i_lh_rod"):
        sw[1:] |= np.abs(np.diff(rec[name])) > th.current_step
    for name in ("diff_pist", "diff_rod"):
        sw[1:] |= np.diff(rec[name]) != 0
    half = max(1, int(round(th.switching_window / rec.dt)))
    out["around valve switching"] = binary_dilation(sw, iterations=half) if sw.any() else sw
    out["pressure high"] = rec["p_pist"] >= th.high_pressure
    out["pressure low"] = rec["p_pist"] < th.high_pressure
    return out


@dataclass(frozen=True)
class RigModel:
    """The rig replayed; ``sensor`` = (offset [m], gain error [-], lag [s]) of x.

    ``drives`` is ``"measured"`` or ``"commanded"`` (see the module docstring).
    """

    rig: RigParams
    sensor: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thresholds: RigRegimeThresholds = field(default_factory=RigRegimeThresholds)
    name: str = "rig"
    nominal_slots: frozenset[str] = frozenset()
    #: finite-difference step of the fits, relative to the parameter but at least this
    #: fraction of its typical magnitude: the adaptive stiff integrator makes the outputs
    #: smooth in the parameters only above its tolerance [-]
    fd_step: float = 0.02
    #: the initial accumulator pressure is the intercept at t0 of a straight line fitted
    #: to the recorded p_acc over this first part of the recording [s] (one noisy sample
    #: would offset the whole predicted p_acc; the accumulator changes slowly)
    init_window: float = 0.05
    drives: str = "measured"
    #: integration slots a period of a measured-drive replay takes (0: the rig file's
    #: ``solver.device_slots``). No firmware runs in such a replay: speed, coil currents
    #: and load-cell force are recorded inputs, the spools' response to them is exact
    #: for any slot length, so the slots are only SDIRK2 substeps. Two (0.5 ms at 1 kHz)
    #: replay 20 s of the bench recording 1.7 times as fast as four and differ from a
    #: tight solve at four (Newton tolerance 0.01) by at most 0.0071 % NRMSE of a
    #: channel's standard deviation, four by 0.0004 % (docs/diagnosis.md).
    replay_slots: int = 2
    #: Newton tolerance and Jacobian reuse of every replay, whatever the rig file says:
    #: the fits' finite differences need outputs smooth in the parameters, and the Newton
    #: error moves an output by up to the tolerance (in state scales, 10 Pa per unit) when
    #: a parameter step changes the iterations. The rig file's 3 (the plant's speed) would
    #: put that floor at 30 Pa, against the 320 Pa of a 1 N step of a friction (the
    #: smallest step of a Coulomb level) on the 63 mm piston
    replay_newton_tol: float = 0.3
    replay_jacobian_reuse: float = 4.5
    #: how far past a sample [s] the replay reads the recording: none, the plant and the
    #: valve dead time are causal (``diagnosis.fit.Problem.train_recording``)
    lookahead: ClassVar[float] = 0.0

    def __post_init__(self) -> None:
        if self.drives not in DRIVES:
            raise ParamError(f"rig model drives: expected one of {list(DRIVES)}, but got "
                             f"{self.drives!r}")

    @property
    def commanded(self) -> bool:
        return self.drives == "commanded"

    @property
    def slot_keys(self) -> dict[str, str]:
        """Slot -> dotted rig key of this replay."""
        return {**SLOT_KEYS, **DRIVE_SLOT_KEYS} if self.commanded else dict(SLOT_KEYS)

    @property
    def inputs(self) -> dict[str, str]:
        return dict(COMMANDED_INPUTS if self.commanded else INPUTS)

    @property
    def outputs(self) -> dict[str, str]:
        return {**OUTPUTS, "speed": "rad/s"} if self.commanded else dict(OUTPUTS)

    @property
    def input_suspects(self) -> dict[str, InputSuspect]:
        """What may be wrong with each recorded input (see :mod:`diagnosis.inputs`)."""
        return dict(COMMANDED_SUSPECTS if self.commanded else INPUT_SUSPECTS)

    @property
    def entry_points(self) -> dict[str, EntryPoint]:
        """Where an unused channel may enter (see :mod:`diagnosis.inputs`)."""
        return dict(COMMANDED_ENTRY_POINTS if self.commanded else ENTRY_POINTS)

    @property
    def responses(self) -> dict[str, str]:
        """Channels the replay computes without comparing them: never a point of entry
        (see :mod:`diagnosis.inputs`)."""
        return dict(RESPONSES)

    @property
    def params(self) -> tuple[Param, ...]:
        return ()

    @property
    def initial_slots(self) -> dict[str, float]:
        """Slots of initial states estimated from the recording (slot -> finite-difference
        step): the fit refines them with every candidate (``diagnosis.fit``)."""
        return dict(INITIAL_SLOTS)

    @property
    def slots(self) -> dict[str, float]:
        out = {k: 0.0 for k in self.slot_keys}
        out.update(zip(SENSOR_SLOTS, self.sensor, strict=True))
        out.update(dict.fromkeys(INITIAL_SLOTS, 0.0))
        return out

    def regimes(self, recording: Recording) -> dict[str, np.ndarray]:
        return rig_regimes(recording, self.thresholds)

    def _rig_with(self, vec: Mapping[str, float]) -> RigParams:
        flat = paramfile.flatten(self.rig)
        changes: dict[str, float] = dict(_NOISELESS)
        changes["solver.newton_tol"] = self.replay_newton_tol
        changes["solver.jacobian_reuse"] = self.replay_jacobian_reuse
        if self.replay_slots and not self.commanded:
            changes["solver.device_slots"] = self.replay_slots
        for slot, key in self.slot_keys.items():
            d = float(vec[slot])
            if d != 0.0:
                if slot == "stribeck_vs":
                    changes[key] = d
                elif slot in RELATIVE_SLOTS:
                    changes[key] = flat[key] * (1.0 + d)
                else:
                    changes[key] = flat[key] + d
        return paramfile.replace(self.rig, changes, source="<rig effects>")

    def simulate(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        """Replay run: predicted outputs (pressures [Pa], position [m], in the commanded
        replay the motor speed [rad/s]), one value per sample."""
        return self._replay(params, recording)[0]

    def respond(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        """The drive's torque [N*m] the replay predicts, one value per sample (NaN where
        the replay fails): in the measured replay the torque that the recorded speed
        implies against the pump's pressures and friction and the shaft's inertia, in the
        commanded replay the simulated inverter's. Not compared in the fit; the selection
        consults it between equally supported sets (``diagnosis.selection``)."""
        rec = recording
        _, trace, rig = self._replay(params, rec)
        if trace is None or rig is None:
            return {"torque": np.full(rec.n, np.nan)}
        if self.commanded:
            return {"torque": trace.aux[:, L.T_MOTOR].copy()}
        w = trace.y[:, L.OMEGA]
        dp = trace.alg[:, L.A_P_A] - trace.alg[:, L.A_P_B]
        pu = rig.pump
        law = cast(Callable[..., tuple[np.ndarray, np.ndarray]], pump_torque.py_func)  # arrays
        t_pump, _ = law(w, dp, pu.displacement / (2.0 * np.pi), pu.friction_torque,
                        pu.viscous_torque, pu.pressure_torque)
        # the speed's change over each period is the torque's work in it: a backward
        # difference (a central one leads the recorded torque by half a period)
        dw = np.diff(w, prepend=w[0]) / rec.dt
        return {"torque": t_pump + rig.inverter.inertia * dw}

    def _replay(self, params: Mapping[str, float], recording: Recording
                ) -> tuple[dict[str, np.ndarray], Trace | None, RigParams | None]:
        """(outputs, the plant's trace, the rig replayed) of :meth:`simulate`; a failed
        replay has NaN outputs and no trace."""
        check_vector(self, params)
        rec = recording
        rec.require({**self.inputs, "x": "m", "p_acc": "Pa"})
        if not rec.is_regular():
            raise RecordingError(f"{rec.source}: expected a regular time base, but got jitter")
        outputs = self.outputs
        try:
            rig = self._rig_with(params)
        except ParamError:
            return {c: np.full(rec.n, np.nan) for c in outputs}, None, None
        cmds = np.zeros((rec.n, L.NC))
        if self.commanded:
            delay = rig.lh_valve.dead_time
            rig = paramfile.replace(rig, {"lh_valve.dead_time": 0.0}, source="<rig effects>")
            cmds[:, L.C_SPEED] = rec["cmd_speed"]
            for col, name in ((L.C_I_LHP, "cmd_i_lh_pist"), (L.C_I_LHR, "cmd_i_lh_rod"),
                              (L.C_DIFF_PIST, "cmd_diff_pist"), (L.C_DIFF_ROD, "cmd_diff_rod")):
                cmds[:, col] = delayed(rec[name], delay / rec.dt)
            mode = "drives"
        else:
            cmds[:, L.C_SPEED] = rec["speed"]
            cmds[:, L.C_I_LHP] = rec["i_lh_pist"]
            cmds[:, L.C_I_LHR] = rec["i_lh_rod"]
            cmds[:, L.C_DIFF_PIST] = rec["diff_pist"]
            cmds[:, L.C_DIFF_ROD] = rec["diff_rod"]
            mode = "replay"
        cmds[:, L.C_FORCE] = rec["f_lc"]
        cmds[:, L.C_ENABLE] = 1.0
        cmds[:, L.C_VALID] = 1.0
        cmds[:, L.C_VALID_VALVES] = 1.0
        cmds[:, L.C_TORQUE_LIMIT] = rig.inverter.peak_torque
        off, gain, tau = (float(params[s]) for s in SENSOR_SLOTS)
        f0 = float(rec["f_lc"][0])
        x0 = (float(rec["x"][0]) - off) / (1.0 + gain) - rig.rig.compliance * f0
        x0 = min(max(x0, 0.0), rig.cylinder.stroke)
        plant = Plant(rig, period=rec.dt, mode=mode, x0=x0, force0=f0,
                      p_acc0=self.initial_p_acc(rec) + float(params["init_p_acc"]))
        try:
            trace = plant.run(cmds)
        except SimulationError:
            return {c: np.full(rec.n, np.nan) for c in outputs}, None, None
        out = {c: trace.channel(c).copy() for c in outputs}
        x = out["x"]
        if tau > 0.0:
            a = np.exp(-rec.dt / tau)
            x, _ = lfilter([1.0 - a], [1.0, -a], x, zi=[a * x[0]])
        out["x"] = off + (1.0 + gain) * x
        return out, trace, rig

    def initial_p_acc(self, rec: Recording) -> float:
        """Accumulator pressure [Pa] at the first sample, estimated over ``init_window``."""
        p = rec["p_acc"]
        n = min(p.size, max(1, int(round(self.init_window / rec.dt))))
        if n < 3:
            return float(p[0])
        k = np.arange(n, dtype=float)
        slope, intercept = np.polyfit(k, p[:n], 1)
        return float(intercept)

    def with_params(self, values: Mapping[str, float]) -> RigModel:
        if values:
            raise ParamError(f"model 'rig': expected no nominal parameters, but got "
                             f"{sorted(values)}")
        return self

    def with_effects(self, values: Mapping[str, Mapping[str, float]]) -> RigModel:
        """A copy with the effects written into the rig parameters (sensor kept aside)."""
        from diagnosis.effects import REGISTRY
        from diagnosis.model import compose

        vec = compose(self, [REGISTRY.get(k) for k in values], values)
        rig = self._rig_with(vec)
        rig = paramfile.replace(rig, {k: paramfile.flatten(self.rig)[k] for k in _NOISELESS})
        sensor = tuple(float(vec[s]) for s in SENSOR_SLOTS)
        return replace(self, rig=rig, sensor=sensor)  # type: ignore[arg-type]

    def to_toml(self) -> str:
        off, gain, tau = self.sensor
        head = ("rig parameters with identified effects\n"
                f"position sensor correction (not a rig.toml key): offset {off} m, "
                f"gain error {gain}, lag {tau} s")
        return paramfile.dumps(self.rig, head)


def load_rig_model(path: str | os.PathLike[str] | None = None, *,
                   drives: str = "measured") -> RigModel:
    """The rig model from a rig TOML (the reference rig if ``path`` is None)."""
    rig = load_rig() if path is None else load_rig(Path(path))
    return RigModel(rig, drives=drives)


def delayed(u: np.ndarray, periods: float) -> np.ndarray:
    """``u`` delayed by ``periods`` samples (fractional: linear interpolation; the first
    value is held before the start)."""
    if periods <= 0.0:
        return np.asarray(u, dtype=float).copy()
    k = np.arange(u.size, dtype=float)
    return np.interp(k - periods, k, u)


def recording_from_trace(trace: object, source: str) -> Recording:
    """A Recording of every measured channel of a :class:`hil.plant.Trace`."""
    t = trace.t - trace.t[0]  # type: ignore[attr-defined]
    units = dict(zip(L.MEAS_NAMES, _units(), strict=True))
    ch = {n: trace.channel(n) for n in L.MEAS_NAMES}  # type: ignore[attr-defined]
    ch["t"] = t
    units["t"] = "s"
    return Recording.from_arrays(ch, units, source=source)


def _units() -> list[str]:
    u = {"p_pist": "Pa", "p_rod": "Pa", "p_A": "Pa", "p_B": "Pa", "p_acc": "Pa", "x": "m",
         "f_lc": "N", "speed": "rad/s", "torque": "N*m", "u_dc": "V", "i_dc": "A",
         "i_lh_pist": "A", "i_lh_rod": "A", "diff_pist": "-", "diff_rod": "-",
         "inverter_state": "-"}
    return [u.get(n, "-") for n in L.MEAS_NAMES]


#: the controller's commands a recording may carry beside the measurements (names as in
#: ``recordings.drives.CHANNELS``) -> command column of the plant
COMMANDS = {"cmd_speed": L.C_SPEED, "cmd_i_lh_pist": L.C_I_LHP, "cmd_i_lh_rod": L.C_I_LHR,
            "cmd_diff_pist": L.C_DIFF_PIST, "cmd_diff_rod": L.C_DIFF_ROD}
COMMAND_UNITS = {"cmd_speed": "rad/s", "cmd_i_lh_pist": "A", "cmd_i_lh_rod": "A",
                 "cmd_diff_pist": "-", "cmd_diff_rod": "-"}


@dataclass(frozen=True)
class RigProfile:
    """The open-loop command profile of :func:`synthesise_rig`.

    A sinusoidal motor-speed request with both load-holding valves open against a rig
    force around a mean. With ``valve_period`` > 0 both valves are closed for the second
    half of every period (the motor then stops), so the valve dynamics show in the
    pressures. With ``diff_rod`` the Diff_rod valve is open throughout: under a pushing
    force the rod side is the low-pressure side, and the differential flow
    (A_pist - A_ann)*v passes through the accumulator. With ``diff_switching`` ("rod" or
    "pist", the valve of the low-pressure side under the profile's force) that Diff valve
    is open but closed for the second half of every ``diff_period`` while the motor turns
    forwards (extending: the low-pressure chamber's port then draws its make-up through
    its check valve; retracting, the valve is the outflow's only way and stays open).
    """

    speed: float = 150.0  # speed request amplitude [rad/s]
    speed_frequency: float = 0.5  # [Hz]
    force: float = -5000.0  # mean rig force [N], + = pulling
    force_amplitude: float = 6000.0  # [N]
    force_frequency: float = 0.3  # [Hz]
    valve_period: float = 0.0  # [s], 0 = valves open throughout
    diff_rod: bool = False
    diff_switching: str = ""  # "", "rod" or "pist"
    diff_period: float = 1.0  # [s]
    x0: float = 0.1  # initial rod position [m]
    p_acc0: float = 3.0e5  # initial accumulator pressure [Pa abs]


@dataclass(frozen=True)
class Acquisition:
    """A truth that differs from the diagnosis model as a real rig and its data logger do.

    The plant's equations run at ``substeps`` times the recording's rate (the drives and
    the rig's force control stay at their 4 kHz: fewer device slots per period),
    noiseless, integrated by the tight-tolerance reference (scipy's Radau at ``rtol``,
    :func:`hil.plant.reference.reference_trace`), not by the fixed-step plant the model
    replays with; the pressure sensors are first-order low-passes of
    ``pressure_bandwidth`` [Hz] (exact for a pressure linear between the fine samples;
    :meth:`rig_file` is the rig file that states it); every sample is taken at its
    nominal time plus a uniform jitter of +-``jitter`` [s] (interpolated on the fine run)
    but stamped at the nominal time; then the sensors' noise and quantisation of the rig
    file are added (pressures, position, load force).
    """

    substeps: int = 4
    pressure_bandwidth: float = 1500.0
    jitter: float = 5e-5
    rtol: float = 1e-6

    def __post_init__(self) -> None:
        if not 1 <= self.substeps <= 16:
            raise ParamError(f"acquisition substeps: expected 1 <= value <= 16, but got "
                             f"{self.substeps}")
        if not 1e-12 <= self.rtol <= 1e-3:
            raise ParamError(f"acquisition rtol: expected 1e-12 <= value <= 1e-3, but got "
                             f"{self.rtol}")
        if self.pressure_bandwidth <= 0.0 or not 0.0 <= self.jitter < 5e-4:
            raise ParamError("acquisition: expected pressure_bandwidth > 0 Hz and "
                             f"0 <= jitter < 0.5 ms, but got {self.pressure_bandwidth} Hz "
                             f"and {self.jitter} s")

    def rig_file(self, rig: RigParams) -> RigParams:
        """``rig`` as the rig file of this acquisition's rig states it: with its pressure
        transmitters' data-sheet bandwidth (``sensors.pressure_bandwidth``)."""
        return paramfile.replace(rig, {"sensors.pressure_bandwidth": self.pressure_bandwidth},
                                 source="<rig file of an acquisition>")


_PRESSURES = ("p_pist", "p_rod", "p_A", "p_B", "p_acc")


def sensor_filter(bandwidth: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The first-order low-pass of ``bandwidth`` [Hz] as a filter on samples every ``h``
    [s], exact for a signal linear between samples (scipy's first-order hold): the
    (numerator, denominator) of :func:`scipy.signal.lfilter`."""
    tau = 1.0 / (2.0 * np.pi * bandwidth)
    num, den, _ = cont2discrete(([1.0], [tau, 1.0]), h, method="foh")
    return np.ravel(num), np.asarray(den, dtype=float)


def _acquired(truth: RigParams, prof: RigProfile, cmds: np.ndarray, dt: float, seed: int,
              acq: Acquisition, sensor: tuple[float, float, float]) -> dict[str, np.ndarray]:
    """The measured channels of one run of ``truth`` acquired as ``acq`` says."""
    s = acq.substeps
    slots = int(truth.solver.device_slots)
    quiet = paramfile.replace(truth, {
        **{k: 0.0 for k in _NOISELESS},
        "sensors.pressure_bandwidth": 0.0,  # the acquisition's transmitters filter below
        "solver.device_slots": max(1, slots // s)}, source="<truth, acquired>")
    trace = reference_trace(
        quiet, InitialConditions(x0=prof.x0, force0=prof.force, p_acc0=prof.p_acc0),
        np.repeat(cmds, s, axis=0), period=dt / s, rtol=acq.rtol, seed=seed)
    n = cmds.shape[0]
    h = dt / s
    tf = trace.t - trace.t[0] + h  # the fine run's sample times from its start [s]
    rng = np.random.default_rng(seed + 11)
    at = dt * np.arange(1, n + 1) + rng.uniform(-acq.jitter, acq.jitter, n)
    at = np.clip(at, tf[0], tf[-1])
    num, den = sensor_filter(acq.pressure_bandwidth, h)
    sn = truth.sensors
    out: dict[str, np.ndarray] = {}
    for name in L.MEAS_NAMES:
        y = trace.channel(name)
        if name in _PRESSURES:
            y, _ = lfilter(num, den, y, zi=lfiltic(num, den, [y[0]], [y[0]]))
        if name in ("diff_pist", "diff_rod", "inverter_state", "valve_fault"):
            out[name] = y[s - 1::s].copy()  # states: the value at the nominal time
            continue
        out[name] = np.interp(at, tf, y)
    for name in _PRESSURES:
        v = out[name] + rng.normal(0.0, sn.pressure_noise, n)
        out[name] = np.clip(sn.pressure_resolution * np.round(v / sn.pressure_resolution),
                            0.0, sn.pressure_range)
    x = np.interp(at, tf, trace.x) + rng.normal(0.0, sn.position_noise, n)
    out["x"] = sensed_position(x, sensor, dt, sn.position_resolution, sn.position_range)
    q = sn.speed_resolution * 2.0 * np.pi / 60.0  # [rad/s] of 1 rpm
    out["speed"] = q * np.round(out["speed"] / q) if q > 0.0 else out["speed"]
    f = out["f_lc"] + rng.normal(0.0, sn.force_noise, n)
    out["f_lc"] = sn.force_resolution * np.round(f / sn.force_resolution)
    return out


def synthesise_rig(changes: Mapping[str, float], *, duration: float = 4.0, seed: int = 0,
                   rig: RigParams | None = None, valve_period: float = 0.0,
                   profile: RigProfile | None = None,
                   sensor: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   acquisition: Acquisition | None = None) -> Recording:
    """A recording of the rig (rig mode, sensor noise on) with rig parameters ``changes``.

    ``changes`` maps dotted rig keys to new values (the hidden truth); ``profile`` is the
    command profile (default :class:`RigProfile` with ``valve_period`` [s]). ``sensor``
    = (offset [m], gain error [-], lag [s]) of the position sensor in the truth: it acts
    on the true position before the sensor's noise and quantisation. Besides every
    measured channel the recording holds the commands (``cmd_*``, see :data:`COMMANDS`).
    ``acquisition``: a truth that is not the diagnosis model's run (:class:`Acquisition`);
    None: the plant at the recording's rate with its own sensor models.
    """
    base = rig if rig is not None else load_rig()
    truth = paramfile.replace(base, dict(changes), source="<truth>")
    prof = profile if profile is not None else RigProfile(valve_period=valve_period)
    dt = 1e-3
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    cmds = np.zeros((n, L.NC))
    cmds[:, L.C_SPEED] = prof.speed * np.sin(2 * np.pi * prof.speed_frequency * t)
    cmds[:, L.C_ENABLE] = 1.0
    cmds[:, L.C_TORQUE_LIMIT] = truth.inverter.peak_torque
    cmds[:, L.C_VALID] = 1.0
    cmds[:, L.C_VALID_VALVES] = 1.0
    cmds[:, L.C_I_LHP] = 1.0
    cmds[:, L.C_I_LHR] = 1.0
    cmds[:, L.C_DIFF_ROD] = float(prof.diff_rod)
    if prof.valve_period > 0.0:
        closed = (t % prof.valve_period) >= 0.5 * prof.valve_period
        cmds[closed, L.C_I_LHP] = 0.0
        cmds[closed, L.C_I_LHR] = 0.0
        cmds[closed, L.C_SPEED] = 0.0
    if prof.diff_switching:
        cols = {"rod": L.C_DIFF_ROD, "pist": L.C_DIFF_PIST}
        if prof.diff_switching not in cols:
            raise ParamError(f"profile diff_switching: expected one of {sorted(cols)} or '', "
                             f"but got {prof.diff_switching!r}")
        closed = ((t % prof.diff_period) >= 0.5 * prof.diff_period) & (
            cmds[:, L.C_SPEED] > 0.0)
        cmds[:, cols[prof.diff_switching]] = np.where(closed, 0.0, 1.0)
    cmds[:, L.C_FORCE] = prof.force + prof.force_amplitude * np.sin(
        2 * np.pi * prof.force_frequency * t)
    name = ", ".join(f"{k}={v}" for k, v in changes.items()) or "reference rig"
    if any(sensor):
        name += f", position sensor (offset, gain error, lag) {sensor}"
    ch = {c: cmds[:, col].copy() for c, col in COMMANDS.items()}
    units = dict(COMMAND_UNITS)
    if acquisition is not None:
        meas = _acquired(truth, prof, cmds, dt, seed, acquisition, sensor)
        meas["t"] = t
        units.update(zip(L.MEAS_NAMES, _units(), strict=True))
        units["t"] = "s"
        name += f", acquired {acquisition}"
        return Recording.from_arrays({**meas, **ch}, units,
                                     source=f"<synthetic rig: {name}, seed {seed}>")
    plant = Plant(truth, period=dt, x0=prof.x0, force0=prof.force, p_acc0=prof.p_acc0,
                  seed=seed)
    trace = plant.run(cmds)
    rec = recording_from_trace(trace, f"<synthetic rig: {name}, seed {seed}>")
    if any(sensor):
        s = truth.sensors
        rng = np.random.default_rng(seed + 7)
        ch["x"] = sensed_position(trace.x + rng.normal(0.0, s.position_noise, n), sensor, dt,
                                   s.position_resolution, s.position_range)
        units["x"] = "m"
    return rec.with_channels(ch, units)


def sensed_position(x: np.ndarray, sensor: tuple[float, float, float], dt: float,
                    resolution: float, span: float | None = None) -> np.ndarray:
    """Position sensor (offset [m], gain error [-], first-order lag [s]) over the rod
    position ``x`` sampled every ``dt``, quantised to ``resolution`` [m] and, with
    ``span``, limited to the range [0, span] [m]."""
    off, gain, tau = sensor
    if tau > 0.0:
        a = np.exp(-dt / tau)
        x, _ = lfilter([1.0 - a], [1.0, -a], x, zi=[a * x[0]])
    x = off + (1.0 + gain) * x
    if resolution > 0.0:
        x = resolution * np.round(x / resolution)
    return np.asarray(x if span is None else np.clip(x, 0.0, span))
