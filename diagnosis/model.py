"""The model interface the diagnosis works on, and composable candidate effects.

A :class:`Model` predicts some channels of a recording (``outputs``) from others
(``inputs``). Its parameter vector is a flat mapping ``name -> value``: the nominal
physical parameters plus *slots*, hooks at which an effect enters the equations with a
neutral value (0 or 1) that leaves the nominal model unchanged. A candidate
:class:`Effect` owns physical parameters (with units and bounds) and says, through
``contribute``, what it adds to which slots. An effect applies to a model exactly when
the model has all the slots it uses, so registering a new effect that maps onto existing
slots needs no change anywhere else.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from eha_ctrl.errors import ParamError
from recordings import Recording


@dataclass(frozen=True)
class Param:
    """A named physical parameter: value, unit and closed bounds ``lo <= value <= hi``."""

    name: str
    value: float
    unit: str
    lo: float
    hi: float
    doc: str = ""
    #: typical magnitude, in the parameter's unit (0: 1 % of the bound span)
    scale: float = 0.0

    @property
    def typical(self) -> float:
        """The magnitude the fit scales this parameter by."""
        return self.scale if self.scale > 0 else 0.01 * (self.hi - self.lo)

    def __post_init__(self) -> None:
        if not self.lo <= self.value <= self.hi:
            raise ParamError(
                f"parameter '{self.name}' [{self.unit}]: expected {self.lo} <= value <= "
                f"{self.hi}, but got {self.value}"
            )


@dataclass(frozen=True)
class Signature:
    """Where an effect shows in the residual: the regime and the regressor it follows."""

    regime: str
    regressor: str


@dataclass(frozen=True)
class Effect:
    """A candidate physical effect the nominal model may have left out.

    ``params`` give the start value (usually the neutral one), unit and bounds of each
    parameter; ``contribute(values)`` maps parameter values to additive slot changes;
    ``main`` names the parameter that characterises the effect; ``starts`` holds extra
    start points for the fit where the cost is not convex; ``rank`` orders effects of
    equal evidence (0 = the common textbook term, higher = a refinement of it);
    ``resolution_samples`` is the floor below which the main parameter is not a finding.
    """

    id: str
    title: str
    params: tuple[Param, ...]
    slots: frozenset[str]
    contribute: Callable[[Mapping[str, float]], Mapping[str, float]]
    enters: str
    signature: Signature
    main: str
    starts: tuple[Mapping[str, float], ...] = ()
    rank: int = 0
    #: the smallest |main parameter| a recording can resolve, in sample periods of the
    #: recording (0: no floor). A pure delay below half a sample is below the recording's
    #: time resolution (its channels are sampled at an unknown phase within the period),
    #: so a fitted set with such a member does not pay.
    resolution_samples: float = 0.0
    #: fitted alone only if its screening step (one Gauss-Newton step from the nominal
    #: model, :func:`diagnosis.fit.screen`) gains; for the effects of a recording's
    #: unused channels, whose number the recording sets
    screen_first: bool = False
    #: its ``starts`` are also tried in every combination it is fitted in (the others at
    #: their warm start), whatever cost they begin at: for a cost whose local minimum
    #: near neutral holds the warm start from the single fits
    restart_in_sets: bool = False

    def param(self, name: str) -> Param:
        """The parameter called ``name``."""
        for p in self.params:
            if p.name == name:
                return p
        raise ParamError(
            f"effect '{self.id}': expected a parameter in {[p.name for p in self.params]}, "
            f"but got '{name}'"
        )


@runtime_checkable
class Model(Protocol):
    """What the diagnosis needs from a plant model."""

    @property
    def name(self) -> str:
        """Short model name."""
        ...

    @property
    def inputs(self) -> Mapping[str, str]:
        """Recording channel -> unit the model reads."""
        ...

    @property
    def outputs(self) -> Mapping[str, str]:
        """Recording channel -> unit the model predicts."""
        ...

    @property
    def params(self) -> tuple[Param, ...]:
        """Nominal physical parameters."""
        ...

    @property
    def slots(self) -> Mapping[str, float]:
        """Slot -> value with no further effect added (neutral, or effects in the model)."""
        ...

    def simulate(self, params: Mapping[str, float], recording: Recording) -> dict[str, np.ndarray]:
        """Predicted output channels, one value per sample of ``recording``."""
        ...

    def regimes(self, recording: Recording) -> dict[str, np.ndarray]:
        """Named boolean masks (one value per sample) of operating regimes."""
        ...

    def with_params(self, values: Mapping[str, float]) -> Model:
        """A copy with these nominal parameter values."""
        ...

    def with_effects(self, values: Mapping[str, Mapping[str, float]]) -> Model:
        """A copy of the model with these effect values made part of it."""
        ...

    def to_toml(self) -> str:
        """The model as a parameter file its simulator loads."""
        ...


def full_vector(model: Model, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """Nominal parameters and neutral slots, with ``overrides`` applied (keys checked)."""
    vec = {p.name: p.value for p in model.params}
    vec.update(model.slots)
    for k, v in (overrides or {}).items():
        if k not in vec:
            raise ParamError(f"model '{model.name}': expected a key in {sorted(vec)}, "
                             f"but got '{k}'")
        vec[k] = float(v)
    return vec


def check_vector(model: Model, params: Mapping[str, float]) -> None:
    """Raise ParamError unless ``params`` holds exactly the model's keys."""
    want = {p.name for p in model.params} | set(model.slots)
    got = set(params)
    if want != got:
        missing, extra = sorted(want - got), sorted(got - want)
        raise ParamError(
            f"model '{model.name}': expected parameter keys {sorted(want)}, but got "
            f"missing {missing} and unknown {extra}"
        )


def supports(model: Model, effect: Effect) -> bool:
    """True if the model has every slot the effect uses."""
    return effect.slots <= set(model.slots)


def compose(
    model: Model,
    effects: Sequence[Effect],
    values: Mapping[str, Mapping[str, float]],
    base: Mapping[str, float] | None = None,
) -> dict[str, float]:
    """The model's parameter vector with each effect's contribution added to its slots.

    ``values[effect.id][param]`` are the effect parameter values; ``base`` is the vector
    to start from (the nominal one if omitted).
    """
    vec = dict(base) if base is not None else full_vector(model)
    for eff in effects:
        if not supports(model, eff):
            raise ParamError(
                f"model '{model.name}': expected an effect using slots in "
                f"{sorted(model.slots)}, but '{eff.id}' uses {sorted(eff.slots)}"
            )
    return add_contributions(vec, effects, values)


def add_contributions(vec: Mapping[str, float], effects: Sequence[Effect],
                      values: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """``vec`` with each effect's slot contributions added (slots must be in ``vec``)."""
    vec = dict(vec)
    for eff in effects:
        vals = values[eff.id]
        unknown = set(vals) - {p.name for p in eff.params}
        if unknown:
            raise ParamError(f"effect '{eff.id}': unknown parameters {sorted(unknown)}")
        full = {p.name: float(vals.get(p.name, p.value)) for p in eff.params}
        for slot, delta in eff.contribute(full).items():
            if slot not in eff.slots:
                raise ParamError(f"effect '{eff.id}': contributes to undeclared slot '{slot}'")
            vec[slot] += float(delta)
    return vec


@dataclass
class Registry:
    """Effects by id. ``register`` refuses a duplicate id."""

    effects: dict[str, Effect] = field(default_factory=dict)

    def register(self, effect: Effect) -> Effect:
        """Add an effect; return it (so it can be used as a decorator result)."""
        if effect.id in self.effects:
            raise ParamError(f"effect registry: expected a new id, but got '{effect.id}' again")
        if effect.main not in {p.name for p in effect.params}:
            raise ParamError(f"effect '{effect.id}': main parameter '{effect.main}' is not one "
                             f"of its parameters")
        self.effects[effect.id] = effect
        return effect

    def get(self, effect_id: str) -> Effect:
        """The effect with this id."""
        try:
            return self.effects[effect_id]
        except KeyError:
            raise ParamError(
                f"effect registry: expected an id in {sorted(self.effects)}, but got "
                f"'{effect_id}'"
            ) from None

    def for_model(self, model: Model) -> list[Effect]:
        """The registered effects the model supports, in registration order."""
        return [e for e in self.effects.values() if supports(model, e)]
