"""The model's recorded inputs as suspects: a gain (or unit) error, an offset, a delay.

A model replays a recording's input channels as if they were exact. A real recording's
inputs are measurements too: a load cell reads 5 % low, a speed signal carries an offset,
one channel is time-stamped 10 ms late on the bus. :class:`WithInputs` wraps any model and
adds, for every input the model declares in ``input_suspects``, the slots

``input_gain:CH`` [-], ``input_offset:CH`` [unit of CH], ``input_delay:CH`` [s],

and replays the input the plant saw as

    u(t) = (1 + gain) * u_rec(t - delay) + offset

(linear interpolation between samples, the first and last values held beyond the ends; a
negative delay means the channel was recorded late). :func:`input_effects` makes the
library effects over those slots (registered in :data:`diagnosis.effects.REGISTRY` the
first time a model offers them), so they are ordinary candidates with parameters, units,
bounds and signatures.

A model declares its suspects as ``input_suspects``: channel -> :class:`InputSuspect`
(which of the three apply, and the offset's bound in the channel's unit); a model without
it has none.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from diagnosis.model import Effect, Model, Param, Signature
from eha_ctrl.errors import ParamError
from recordings import Recording

#: the bound of a gain error [-] and of a delay [s] of an input channel
GAIN_BOUND = 0.3
DELAY_BOUND = 0.05
#: a delay below this many sample periods is not a finding (see Effect.resolution_samples)
DELAY_RESOLUTION = 0.5
KINDS = ("gain", "offset", "delay")


@dataclass(frozen=True)
class InputSuspect:
    """What may be wrong with one recorded input: ``offset`` is the bound of an offset in
    the channel's unit (0: none); ``gain`` and ``delay`` say whether those apply (an
    on/off channel has no gain or offset, only a delay)."""

    offset: float = 0.0
    gain: bool = True
    delay: bool = True

    def kinds(self) -> tuple[str, ...]:
        return tuple(k for k, on in zip(KINDS, (self.gain, self.offset > 0.0, self.delay),
                                        strict=True) if on)


def slot(kind: str, channel: str) -> str:
    """The slot of one kind of input error on one channel."""
    return f"input_{kind}:{channel}"


def _effect(kind: str, channel: str, unit: str, spec: InputSuspect) -> Effect:
    s = slot(kind, channel)
    if kind == "gain":
        p = Param("gain_error", 0.0, "-", -GAIN_BOUND, GAIN_BOUND,
                  f"the plant saw (1 + gain_error) times the recorded {channel}", 0.01)
        enters = f"{channel} = (1 + gain_error)*{channel}_recorded (a gain or unit error)"
        sig = Signature(f"large |{channel}|", channel)
        starts: tuple[Mapping[str, float], ...] = ()
    elif kind == "offset":
        p = Param("offset", 0.0, unit, -spec.offset, spec.offset,
                  f"added to the recorded {channel}", 0.01 * spec.offset)
        enters = f"{channel} = {channel}_recorded + offset"
        sig = Signature("all, including standstill", "1")
        starts = ()
    else:
        p = Param("delay", 0.0, "s", -DELAY_BOUND, DELAY_BOUND,
                  f"the plant saw the recorded {channel} this much later (negative: earlier)",
                  1e-3)
        enters = f"{channel}(t) = {channel}_recorded(t - delay)"
        sig = Signature(f"changes of {channel}", f"d{channel}/dt")
        starts = ({"delay": 0.005}, {"delay": -0.005}, {"delay": 0.02})

    def contribute(v: Mapping[str, float]) -> Mapping[str, float]:
        return {s: v[p.name]}

    return Effect(id=s, title=f"{channel}: {kind} error of the recorded input", params=(p,),
                  slots=frozenset({s}), contribute=contribute,
                  enters=enters, signature=sig, main=p.name, starts=starts, rank=1,
                  resolution_samples=DELAY_RESOLUTION if kind == "delay" else 0.0)


def input_effects(model: Model) -> list[Effect]:
    """The input effects of ``model`` (empty without ``input_suspects``)."""
    specs: Mapping[str, InputSuspect] = getattr(model, "input_suspects", {}) or {}
    out = []
    for ch, spec in specs.items():
        if ch not in model.inputs:
            raise ParamError(f"model '{model.name}': input suspect '{ch}' is not one of its "
                             f"inputs {sorted(model.inputs)}")
        out += [_effect(k, ch, model.inputs[ch], spec) for k in spec.kinds()]
    return out


def recorded(effect: Effect, rec: Recording, model: Model) -> bool:
    """False for an input effect of ``model`` on a channel ``rec`` does not hold (an
    optional input): there is nothing to fit."""
    specs = getattr(model, "input_suspects", {}) or {}
    return all(s.split(":", 1)[1] in rec.channels for s in effect.slots
               if s.startswith("input_") and s.split(":", 1)[1] in specs)


def shifted(rec: Recording, channel: str, gain: float, offset: float, delay: float
            ) -> np.ndarray:
    """``(1 + gain) * u(t - delay) + offset`` of one channel of ``rec``."""
    t = rec.t
    u = rec[channel]
    if delay != 0.0:
        u = np.interp(t - delay, t, u)
    return (1.0 + gain) * u + offset


@dataclass(frozen=True)
class WithInputs:
    """``inner`` with its recorded inputs as suspects (see the module docstring).

    ``corrections`` (slot -> value) are input errors made part of the model by
    :meth:`with_effects`; they are applied before the ones a fit tries.
    """

    inner: Any
    corrections: Mapping[str, float] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:  # the inner model's own attributes
        if name in ("inner", "corrections"):
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def inputs(self) -> Mapping[str, str]:
        return self.inner.inputs

    @property
    def outputs(self) -> Mapping[str, str]:
        return self.inner.outputs

    @property
    def params(self) -> tuple[Param, ...]:
        return self.inner.params

    @property
    def input_slots(self) -> tuple[str, ...]:
        specs: Mapping[str, InputSuspect] = self.inner.input_suspects
        return tuple(slot(k, ch) for ch, spec in specs.items() for k in spec.kinds())

    @property
    def slots(self) -> dict[str, float]:
        return {**self.inner.slots, **{s: 0.0 for s in self.input_slots}}

    def regimes(self, recording: Recording) -> dict[str, np.ndarray]:
        return self.inner.regimes(recording)

    def _recording(self, params: Mapping[str, float], rec: Recording) -> Recording:
        changed: dict[str, np.ndarray] = {}
        for ch in getattr(self.inner, "input_suspects", {}):
            if ch not in rec.channels:
                continue
            g, o, d = (float(params.get(slot(k, ch), 0.0)) + self.corrections.get(slot(k, ch), 0.0)
                       for k in KINDS)
            if g or o or d:
                changed[ch] = shifted(rec, ch, g, o, d)
        return rec.with_channels(changed, {c: rec.units[c] for c in changed}) if changed else rec

    def simulate(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        own = set(self.input_slots)
        inner = {k: v for k, v in params.items() if k not in own}
        return self.inner.simulate(inner, self._recording(params, recording))

    def with_params(self, values: Mapping[str, float]) -> WithInputs:
        return WithInputs(self.inner.with_params(values), self.corrections)

    def with_effects(self, values: Mapping[str, Mapping[str, float]]) -> WithInputs:
        own = set(self.input_slots)
        mine = {k: v for k, v in values.items() if k in own}
        corr = dict(self.corrections)
        for eid, vals in mine.items():
            (v,) = vals.values()
            corr[eid] = corr.get(eid, 0.0) + float(v)
        rest = {k: v for k, v in values.items() if k not in own}
        return WithInputs(self.inner.with_effects(rest) if rest else self.inner, corr)

    def to_toml(self) -> str:
        text = self.inner.to_toml()
        if not any(self.corrections.values()):
            return text
        lines = ["# recorded inputs corrected before the replay (not part of the model file):"]
        lines += [f"#   {k} = {v!r}" for k, v in sorted(self.corrections.items()) if v]
        return "\n".join(lines) + "\n" + text


def with_inputs(model: Model) -> Model:
    """``model`` with its input suspects (itself if it declares none, or is wrapped)."""
    if isinstance(model, WithInputs) or not getattr(model, "input_suspects", None):
        return model
    from diagnosis.effects import REGISTRY

    for eff in input_effects(model):
        if eff.id not in REGISTRY.effects:
            REGISTRY.register(eff)
    return WithInputs(model)
