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

Points of entry. A recording often holds channels the model does not use, and one of them
may act on the system in a way its name or unit does not tell (an external force pulse, a
second load, a command added to an actuator's). A model declares where an extra input can
enter as ``entry_points``: name -> :class:`EntryPoint` (the model input the extra quantity
adds to, and its bound); an entry whose input is a measurement that already contains such
an addition (a measured speed contains any extra speed command) is not declared. For every
unused analogue channel CH of the recording (:func:`unused_channels`) and every entry E,

``entry:CH>E``: amplitude [unit of E's input], the input becoming
    u_E(t) = u_E,recorded(t) + amplitude * CH(t) / rms(CH)

is a candidate (rms over the recording the wrapper was made for, kept with it, so a found
entry is a fixed gain amplitude/rms(CH) on any later recording). These candidates are
screened before they are fitted (``Effect.screen_first``).

A channel the model itself computes without comparing it, declared as ``responses``
(channel -> unit: the motor torque and the DC-link current of a drive whose speed the
model replays), is the system's own response to what the model already has. It is never
offered as a point of entry: fed back into the model it would carry the recording's
deviation from the model back in and could stand in for any effect that changes the
pressures (a mass, a friction). It is still an unused channel, and its correlation with
the residual is still reported.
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
#: the spacing [s] of the starts of an on/off state's delay: the state reaches a replay as
#: a step at a whole sample, so its training cost is a staircase in the delay, flat between
#: samples, where a gradient method does not move; the fit starts from every point of this
#: grid over the bound (each a replay, pursued only if it begins below the best so far)
ON_OFF_DELAY_STEP = 1e-3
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


@dataclass(frozen=True)
class EntryPoint:
    """Where an extra input can enter a model: added to the model input ``channel``, up to
    ``bound`` in that input's unit; ``doc`` says what it is physically."""

    channel: str
    bound: float
    doc: str = ""


#: an unused channel with fewer distinct values is a state, flag or counter, not analogue
MIN_DISTINCT = 16
#: an unused channel this correlated with a channel the model uses is a copy of it
COPY_CORRELATION = 0.999
#: a channel whose samples are less correlated with their neighbours is not band-limited
#: (a checksum, a random code): nothing physical it drives could follow it
MIN_AUTOCORRELATION = 0.5


def entry_slot(channel: str, entry: str) -> str:
    """The slot of the unused channel ``channel`` entering at ``entry``."""
    return f"entry:{channel}>{entry}"


def unused_channels(model: Model, rec: Recording) -> dict[str, float]:
    """The recording's unused analogue channels with their rms: not a model input or
    output or the time, finite, at least :data:`MIN_DISTINCT` distinct values,
    band-limited (lag-1 autocorrelation at least :data:`MIN_AUTOCORRELATION`), and not a
    copy (|correlation| >= :data:`COPY_CORRELATION`) of a channel the model uses."""
    used = set(model.inputs) | set(model.outputs) | {rec.time}
    ref = [np.asarray(rec[c], dtype=float) for c in used if c in rec.channels and c != rec.time]
    ref = [r for r in ref if np.all(np.isfinite(r)) and np.std(r) > 0]
    out: dict[str, float] = {}
    for name in rec.names:
        if name in used or name not in rec.channels:
            continue
        x = np.asarray(rec[name], dtype=float)
        if x.size != rec.n or not np.all(np.isfinite(x)) or np.unique(x).size < MIN_DISTINCT:
            continue
        if float(np.corrcoef(x[1:], x[:-1])[0, 1]) < MIN_AUTOCORRELATION:
            continue
        if any(abs(float(np.corrcoef(x, r)[0, 1])) >= COPY_CORRELATION for r in ref):
            continue
        out[name] = float(np.sqrt(np.mean(x ** 2)))
    return out


def _entry_effect(channel: str, entry: str, ep: EntryPoint, unit: str) -> Effect:
    s = entry_slot(channel, entry)
    p = Param("amplitude", 0.0, unit, -ep.bound, ep.bound,
              f"rms of what {channel} adds to {ep.channel} ({ep.doc or entry})",
              0.01 * ep.bound)

    def contribute(v: Mapping[str, float]) -> Mapping[str, float]:
        return {s: v[p.name]}

    return Effect(id=s, title=f"the unused channel {channel} entering as {ep.doc or entry}",
                  params=(p,), slots=frozenset({s}), contribute=contribute,
                  enters=f"{ep.channel} += amplitude*{channel}/rms({channel})",
                  signature=Signature(f"large |{channel}|", channel), main=p.name, rank=2,
                  screen_first=True)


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
        if spec.gain or spec.offset > 0.0:
            starts = ({"delay": 0.005}, {"delay": -0.005}, {"delay": 0.02})
        else:  # an on/off state: the grid of ON_OFF_DELAY_STEP
            n = int(round(DELAY_BOUND / ON_OFF_DELAY_STEP))
            starts = tuple({"delay": k * ON_OFF_DELAY_STEP} for k in range(-n + 1, n) if k)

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
    optional input), or for a delay of a channel that never changes in ``rec``: there is
    nothing to fit."""
    specs = getattr(model, "input_suspects", {}) or {}
    entries = getattr(model, "entries", {}) or {}
    for s in effect.slots:
        ch = s.split(":", 1)[1] if s.startswith("input_") else ""
        if ch in specs:
            if ch not in rec.channels:
                return False
            if s.startswith("input_delay:") and np.ptp(rec[ch]) == 0.0:
                return False
    return all(_entry_channel(s) in rec.channels for s in effect.slots
               if s.startswith("entry:") and _entry_channel(s) in entries)


def _entry_channel(s: str) -> str:
    return s.split(":", 1)[1].rsplit(">", 1)[0]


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

    ``corrections`` (slot -> value) are input errors and entries made part of the model
    by :meth:`with_effects`; they are applied before the ones a fit tries. ``entries``:
    the unused channels offered at the inner model's ``entry_points``, with their rms in
    the recording the wrapper was made for.
    """

    inner: Any
    corrections: Mapping[str, float] = field(default_factory=dict)
    entries: Mapping[str, float] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:  # the inner model's own attributes
        if name in ("inner", "corrections", "entries"):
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
    def entry_points(self) -> Mapping[str, EntryPoint]:
        return getattr(self.inner, "entry_points", {}) or {}

    @property
    def lookahead(self) -> float | None:
        """The inner model's, plus the largest input delay a fit may try: a negative delay
        reads an input that far ahead (None: the inner model declares none)."""
        la = getattr(self.inner, "lookahead", None)
        return None if la is None else float(la) + DELAY_BOUND

    @property
    def input_slots(self) -> tuple[str, ...]:
        specs: Mapping[str, InputSuspect] = getattr(self.inner, "input_suspects", {}) or {}
        return (tuple(slot(k, ch) for ch, spec in specs.items() for k in spec.kinds())
                + tuple(entry_slot(ch, e) for ch in self.entries for e in self.entry_points))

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
        for ch, rms in self.entries.items():
            if ch not in rec.channels or rms == 0.0:
                continue
            for e, ep in self.entry_points.items():
                s = entry_slot(ch, e)
                a = float(params.get(s, 0.0)) + self.corrections.get(s, 0.0)
                if a:
                    base = changed.get(ep.channel)
                    if base is None:
                        base = (rec[ep.channel] if ep.channel in rec.channels
                                else np.zeros(rec.n))
                    changed[ep.channel] = base + a * np.asarray(rec[ch], dtype=float) / rms
        if not changed:
            return rec
        units = {c: rec.units[c] if c in rec.channels else self.inner.inputs[c] for c in changed}
        return rec.with_channels(changed, units)

    def _inner_call(self, params: Mapping[str, float], recording: Recording
                    ) -> tuple[dict[str, float], Recording]:
        """(the inner model's own slots of ``params``, the recording as the input slots
        correct it): the arguments of a call of the inner model."""
        own = set(self.input_slots)
        inner = {k: v for k, v in params.items() if k not in own}
        return inner, self._recording(params, recording)

    def simulate(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        return self.inner.simulate(*self._inner_call(params, recording))

    def respond(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        """The inner model's predicted responses (its optional ``respond``) on the
        recording as the input slots of ``params`` correct it; {} if it has none."""
        respond = getattr(self.inner, "respond", None)
        return {} if respond is None else respond(*self._inner_call(params, recording))

    def with_params(self, values: Mapping[str, float]) -> WithInputs:
        return WithInputs(self.inner.with_params(values), self.corrections, self.entries)

    def with_effects(self, values: Mapping[str, Mapping[str, float]]) -> WithInputs:
        own = set(self.input_slots)
        mine = {k: v for k, v in values.items() if k in own}
        corr = dict(self.corrections)
        for eid, vals in mine.items():
            (v,) = vals.values()
            corr[eid] = corr.get(eid, 0.0) + float(v)
        rest = {k: v for k, v in values.items() if k not in own}
        return WithInputs(self.inner.with_effects(rest) if rest else self.inner, corr,
                          self.entries)

    def to_toml(self) -> str:
        text = self.inner.to_toml()
        if not any(self.corrections.values()):
            return text
        lines = ["# recorded inputs corrected before the replay (not part of the model file):"]
        for k, v in sorted(self.corrections.items()):
            if not v:
                continue
            if k.startswith("entry:"):
                ch = _entry_channel(k)
                ep = self.entry_points[k.rsplit(">", 1)[1]]
                unit = self.inner.inputs.get(ep.channel, "?")
                lines.append(f"#   {k} = {v!r} {unit} rms, i.e. {ep.channel} += "
                             f"{v / self.entries[ch]!r} {unit} per unit of {ch}")
            else:
                lines.append(f"#   {k} = {v!r}")
        return "\n".join(lines) + "\n" + text


def with_inputs(model: Model, rec: Recording | None = None) -> Model:
    """``model`` with its input suspects and, given the recording ``rec``, the points of
    entry of ``rec``'s unused channels (itself if it declares neither, or is wrapped)."""
    if isinstance(model, WithInputs):
        return model
    points: Mapping[str, EntryPoint] = getattr(model, "entry_points", {}) or {}
    responses = set(getattr(model, "responses", {}) or {})
    entries = ({ch: rms for ch, rms in unused_channels(model, rec).items()
                if ch not in responses} if rec is not None and points else {})
    if not getattr(model, "input_suspects", None) and not entries:
        return model
    from diagnosis.effects import REGISTRY

    effects = input_effects(model)
    for ch in entries:
        for e, ep in points.items():
            if ep.channel not in model.inputs:
                raise ParamError(f"model '{model.name}': entry point '{e}' adds to "
                                 f"'{ep.channel}', which is not one of its inputs "
                                 f"{sorted(model.inputs)}")
            effects.append(_entry_effect(ch, e, ep, model.inputs[ep.channel]))
    for eff in effects:
        if eff.id not in REGISTRY.effects:
            REGISTRY.register(eff)
    return WithInputs(model, entries=entries)
