"""The EMPS electro-mechanical positioning axis as a diagnosable model.

Closed loop with the known controller (EMPS benchmark description)::

    nu = kp*kv*(qg - q) - kv*qdot,  |nu| <= u_max,   force = gtau*nu
    M*qddot = gtau*nu + f_ext - F0 - Fv*qdot - friction(qdot)

with qdot estimated by the controller as (q_k - q_{k-2})/(2 dt). Inputs: the reference
``qg`` [m] and, where the recording has it, an external force ``f_ext`` [N] (zero
otherwise). No recorded channel is taken for that force by its name: a channel that may
act on the axis (the benchmark's ``pulses_N``) is an unused channel, and whether it enters
as a force, and with which gain, is the point-of-entry effect ``entry:CH>force`` of the
diagnosis (:data:`ENTRY_POINTS`, :mod:`diagnosis.inputs`).
Outputs: the measured position ``qm`` [m] and the control voltage ``vir`` [V]
(the recorded vir is the controller output, so a forward run must reproduce both).
The nominal model is mass + viscous friction; friction, offset and position-sensor
effects enter through slots (see :mod:`diagnosis.effects`).

Note: the plant is invariant to a shift of position, and the run starts from the
measured position, so a constant ``sensor_offset`` is not observable in this model.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from diagnosis import emps_kernel as K
from diagnosis.effects import REGISTRY
from diagnosis.inputs import EntryPoint
from diagnosis.model import Param, add_contributions, check_vector
from diagnosis.regimes import MotionThresholds, motion_regimes
from eha_ctrl import paramfile
from eha_ctrl.errors import ParamError, RecordingError
from eha_ctrl.paramfile import param, section
from recordings import Recording

#: published EMPS drive and controller constants (EMPS benchmark description, sec. 1.3)
NOMINAL_TOML = Path(__file__).with_name("emps_nominal.toml")

#: where an unused channel may enter (diagnosis.inputs): a force on the moving mass, up
#: to 100 N rms (the axis moves with some 20 N of Coulomb friction)
ENTRY_POINTS = {"force": EntryPoint("f_ext", 100.0, "a force on the moving mass")}

SLOTS = {
    "mass": 0.0, "viscous": 0.0, "coulomb_pos": 0.0, "coulomb_neg": 0.0,
    "stribeck_peak": 0.0, "stribeck_vs": 0.0, "force_offset": 0.0,
    "sensor_offset": 0.0, "sensor_gain": 0.0, "sensor_tau": 0.0,
}


@dataclass(frozen=True)
class Axis:
    """Nominal mechanics."""

    mass: float = param("kg", 1e-3, 1e5, doc="moving mass seen at the load")
    viscous: float = param("N*s/m", 0.0, 1e6, doc="viscous friction coefficient")


@dataclass(frozen=True)
class Controller:
    """The known position/velocity controller and drive."""

    kp: float = param("1/s", 0.0, 1e4, doc="outer (position) loop gain")
    kv: float = param("V/(m/s)", 0.0, 1e5, doc="inner (velocity) loop gain")
    gtau: float = param("N/V", 0.0, 1e5, doc="drive gain")
    u_max: float = param("V", 0.0, 1e3, doc="control voltage saturation")


@dataclass(frozen=True)
class Numerics:
    """Integration settings."""

    v_reg: float = param("m/s", 1e-6, 1.0, doc="velocity of the tanh regularisation of sign(v)")
    substeps: int = param("-", 1, 100, doc="integration substeps per sample period")


@dataclass(frozen=True)
class EmpsParams:
    """The EMPS model file (without the optional [effects.*] tables)."""

    axis: Axis = section(Axis)
    controller: Controller = section(Controller)
    numerics: Numerics = section(Numerics)


@dataclass(frozen=True)
class EmpsModel:
    """The EMPS axis; ``effects`` are the effect values already part of this model."""

    p: EmpsParams
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    thresholds: MotionThresholds = field(default_factory=MotionThresholds)
    name: str = "emps"
    #: slots that only re-parameterise a nominal parameter (M, Fv)
    nominal_slots: frozenset[str] = frozenset({"mass", "viscous"})
    #: how far past a sample [s] the replay reads the recording: none, the closed loop
    #: runs forward in time (``diagnosis.fit.Problem.train_recording``)
    lookahead: ClassVar[float] = 0.0

    @property
    def inputs(self) -> dict[str, str]:
        return {"qg": "m", "f_ext": "N"}

    @property
    def entry_points(self) -> dict[str, EntryPoint]:
        """Where an unused channel may enter: a force on the moving mass."""
        return dict(ENTRY_POINTS)

    @property
    def outputs(self) -> dict[str, str]:
        return {"qm": "m", "vir": "V"}

    @property
    def params(self) -> tuple[Param, ...]:
        a = self.p.axis
        return (Param("M", a.mass, "kg", 1e-3, 1e5, "nominal moving mass"),
                Param("Fv", a.viscous, "N*s/m", 0.0, 1e6, "nominal viscous friction"))

    @property
    def slots(self) -> dict[str, float]:
        effs = [REGISTRY.get(k) for k in self.effects]
        return add_contributions(SLOTS, effs, self.effects)

    def regimes(self, recording: Recording) -> dict[str, np.ndarray]:
        """Motion regimes from the measured position."""
        return motion_regimes(recording, "qm", self.thresholds)

    def simulate(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        """Closed-loop run over the whole recording: {"qm": [m], "vir": [V], "v": [m/s]}."""
        check_vector(self, params)
        check_constants(self.p, recording)
        return run(self.p, params, recording)

    def with_params(self, values: Mapping[str, float]) -> EmpsModel:
        """A copy with nominal ``M`` [kg] and/or ``Fv`` [N*s/m] replaced (validated)."""
        keys = {"M": "axis.mass", "Fv": "axis.viscous"}
        for k in values:
            if k not in keys:
                raise ParamError(f"model 'emps': expected a parameter in {sorted(keys)}, "
                                 f"but got '{k}'")
        p = paramfile.replace(self.p, {keys[k]: float(v) for k, v in values.items()})
        return EmpsModel(p, self.effects, self.thresholds, self.name, self.nominal_slots)

    def with_effects(self, values: Mapping[str, Mapping[str, float]]) -> EmpsModel:
        """A copy with these effect values added to the ones already in the model.

        Values of an effect already present are added parameter by parameter.
        """
        merged = {k: dict(v) for k, v in self.effects.items()}
        for eid, vals in values.items():
            REGISTRY.get(eid)
            cur = merged.setdefault(eid, {})
            for k, v in vals.items():
                cur[k] = cur.get(k, 0.0) + float(v)
        return EmpsModel(self.p, merged, self.thresholds, self.name, self.nominal_slots)

    def to_toml(self) -> str:
        """The model file text (see :func:`load_model`)."""
        return dumps_model(self, "EMPS axis model: nominal parameters and identified effects")


#: relative difference between a recording's stored gains and the model's tolerated [-]
GAIN_TOLERANCE = 1e-3


def check_constants(p: EmpsParams, rec: Recording) -> None:
    """Raise RecordingError if the recording's stored kp, kv, gtau differ from the model's."""
    c = p.controller
    for key, mine in (("kp", c.kp), ("kv", c.kv), ("gtau", c.gtau)):
        if key in rec.constants:
            got = rec.constants[key]
            if abs(got - mine) > GAIN_TOLERANCE * abs(mine):
                raise RecordingError(
                    f"{rec.source}: constant '{key}': expected {mine} as in the model, "
                    f"but got {got}"
                )


def run(p: EmpsParams, vec: Mapping[str, float], rec: Recording,
        noise: np.ndarray | None = None, resolution: float = 0.0) -> dict[str, np.ndarray]:
    """Simulate; ``noise`` [m] is added to the position the controller reads, which is
    then rounded to ``resolution`` [m] if > 0 (both for synthesis; a model run has none).

    ``vec`` holds the nominal ``M`` [kg], ``Fv`` [N*s/m] and every slot of :data:`SLOTS`.
    Returns {"qm": [m], "vir": [V], "v": true velocity [m/s]}.
    """
    rec.require({"qg": "m", "qm": "m"})
    if not rec.is_regular():
        raise RecordingError(f"{rec.source}: expected a regular time base, but got jitter "
                             "above 1 % of the period")
    qg = np.ascontiguousarray(rec["qg"])
    if "f_ext" in rec.channels:
        fext = np.ascontiguousarray(rec["f_ext"])
    else:
        fext = np.zeros(rec.n)
    nz = np.zeros(rec.n) if noise is None else np.ascontiguousarray(noise, dtype=float)
    c = p.controller
    arr = np.zeros(K.NP)
    arr[K.P_KP], arr[K.P_KV], arr[K.P_GTAU], arr[K.P_UMAX] = c.kp, c.kv, c.gtau, c.u_max
    arr[K.P_MASS] = vec["M"] + vec["mass"]
    arr[K.P_VISC] = vec["Fv"] + vec["viscous"]
    arr[K.P_FCP], arr[K.P_FCN] = vec["coulomb_pos"], vec["coulomb_neg"]
    arr[K.P_SPEAK], arr[K.P_SVS] = vec["stribeck_peak"], vec["stribeck_vs"]
    arr[K.P_OFF] = vec["force_offset"]
    arr[K.P_SOFF], arr[K.P_SGAIN], arr[K.P_STAU] = (
        vec["sensor_offset"], vec["sensor_gain"], vec["sensor_tau"])
    arr[K.P_VREG] = p.numerics.v_reg
    arr[K.P_QUANT] = resolution
    qm = rec["qm"]
    dt = rec.dt
    y, u, v = K.simulate_emps(qg, fext, nz, dt, arr, int(p.numerics.substeps),
                              float(qm[0]), float((qm[1] - qm[0]) / dt))
    return {"qm": y, "vir": u, "v": v}


def load_model(path: str | os.PathLike[str] = NOMINAL_TOML) -> EmpsModel:
    """Load an EMPS model file: [axis], [controller], [numerics] and optional [effects.ID]."""
    src = Path(path)
    try:
        data = tomllib.loads(src.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamError(f"{src}: cannot read model file: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParamError(f"{src}: invalid TOML: {exc}") from None
    raw_effects = data.pop("effects", {})
    p = paramfile.load(EmpsParams, data, source=str(src))
    effects: dict[str, dict[str, float]] = {}
    for eid, vals in raw_effects.items():
        eff = REGISTRY.get(eid)
        if not eff.slots <= set(SLOTS):
            raise ParamError(f"{src}: effect '{eid}': expected an effect the EMPS model "
                             f"supports, but it uses slots {sorted(eff.slots)}")
        out: dict[str, float] = {}
        for k, v in vals.items():
            spec = eff.param(k)
            if not isinstance(v, (int, float)) or not spec.lo <= v <= spec.hi:
                raise ParamError(f"{src}: key 'effects.{eid}.{k}' [{spec.unit}]: expected "
                                 f"{spec.lo} <= value <= {spec.hi}, but got {v!r}")
            out[k] = float(v)
        missing = {q.name for q in eff.params} - set(out)
        if missing:
            raise ParamError(f"{src}: effect '{eid}': missing keys {sorted(missing)}")
        effects[eid] = out
    return EmpsModel(p, effects)


def dumps_model(model: EmpsModel, header: str = "") -> str:
    """TOML text of a model (loadable by :func:`load_model`), effects with their units."""
    text = paramfile.dumps(model.p, header)
    if model.effects:
        lines = []
        for eid, vals in model.effects.items():
            eff = REGISTRY.get(eid)
            lines.append(f"\n# {eff.title}: {eff.enters}")
            lines.append(f"[effects.{eid}]")
            for k, v in vals.items():
                lines.append(f"{k} = {float(v)!r}  # [{eff.param(k).unit}] {eff.param(k).doc}")
        text += "\n".join(lines) + "\n"
    return text
