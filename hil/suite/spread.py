"""Rig variants: a rig that differs from its data sheet the way a real machine does.

A variant is a set of overrides of rig parameters (dotted keys of the rig file, e.g.
``"pump.leakage"``, with absolute values in the file's SI units), applied on top of a base
rig by :func:`apply_variant`. :func:`draw_variant` draws one within :data:`SPREAD`:

=====================  ==========================================  =====================
what                   rig parameters                              range
=====================  ==========================================  =====================
internal leakage       ``pump.leakage``, ``cylinder.leakage``      x0.5 ... x3 (oil 20-70 degC,
                                                                   wear); the cylinder's
                                                                   nominal 0 stays 0
effective bulk modulus ``oil.bulk_modulus``                        0.6 ... 1.5 GPa (air)
friction               ``friction.coulomb_pos/neg``, ``viscous``   x0.5 ... x2
moving mass            ``rig.moving_mass``                         x0.5 ... x2
valve time constants   ``lh_valve.time_constant``,                 x0.7 ... x1.5
                       ``lh_valve.coil_time_constant``,
                       ``diff_valve.switch_time``
accumulator precharge  ``accumulator.precharge``                   x0.75 ... x1.25
inverter speed loop    ``inverter.speed_kp``, ``inverter.speed_ki``  x0.7 ... x1.3
=====================  ==========================================  =====================

Factors are drawn log-uniformly (as likely halved as doubled), the bulk modulus uniformly;
one factor moves every parameter of its row together.

>>> import numpy as np
>>> from hil.plant.params import load_rig
>>> v = draw_variant(np.random.default_rng(7), load_rig())
>>> sorted(v)[:3]
['accumulator.precharge', 'cylinder.leakage', 'diff_valve.switch_time']
>>> rig = apply_variant(load_rig(), v)
>>> rig.pump.leakage == v["pump.leakage"]
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from eha_ctrl.paramfile import replace
from hil.plant.params import RigParams

__all__ = ["SPREAD", "Row", "apply_variant", "draw_variant", "variant_label"]


@dataclasses.dataclass(frozen=True)
class Row:
    """One row of the spread: ``keys`` move together, by a factor in [lo, hi] (``absolute``:
    the value itself in [lo, hi], in the keys' SI unit)."""

    name: str
    keys: tuple[str, ...]
    lo: float
    hi: float
    absolute: bool = False


SPREAD: tuple[Row, ...] = (
    Row("leakage", ("pump.leakage", "cylinder.leakage"), 0.5, 3.0),
    Row("bulk_modulus", ("oil.bulk_modulus",), 0.6e9, 1.5e9, absolute=True),
    Row("friction", ("friction.coulomb_pos", "friction.coulomb_neg", "friction.viscous"),
        0.5, 2.0),
    Row("mass", ("rig.moving_mass",), 0.5, 2.0),
    Row("valve_time", ("lh_valve.time_constant", "lh_valve.coil_time_constant",
                       "diff_valve.switch_time"), 0.7, 1.5),
    Row("precharge", ("accumulator.precharge",), 0.75, 1.25),
    Row("speed_loop", ("inverter.speed_kp", "inverter.speed_ki"), 0.7, 1.3),
)


def _get(rig: RigParams, key: str) -> float:
    section, _, name = key.partition(".")
    return float(getattr(getattr(rig, section), name))


def draw_variant(rng: np.random.Generator, base: RigParams) -> dict[str, float]:
    """A variant within :data:`SPREAD` around ``base``: dotted key -> value [SI]."""
    out: dict[str, float] = {}
    for row in SPREAD:
        if row.absolute:
            x = float(rng.uniform(row.lo, row.hi))
            out.update(dict.fromkeys(row.keys, x))
        else:
            f = math.exp(float(rng.uniform(math.log(row.lo), math.log(row.hi))))
            out.update({k: _get(base, k) * f for k in row.keys})
    return out


def apply_variant(base: RigParams, variant: Mapping[str, Any], source: str = "variant"
                  ) -> RigParams:
    """``base`` with the overrides of ``variant`` (dotted key -> value), validated like a rig
    file (ParamError naming the key, unit and bound otherwise)."""
    return replace(base, variant, source=source)


def variant_label(base: RigParams, variant: Mapping[str, float]) -> str:
    """A short text of the variant for the report: each row's factor (or value)."""
    parts = []
    for row in SPREAD:
        k = row.keys[0]
        if k not in variant:
            continue
        if row.absolute:
            parts.append(f"{row.name} {variant[k] / 1e9:.2f} GPa" if "bulk" in k
                         else f"{row.name} {variant[k]:.3g}")
        else:
            nominal = _get(base, k)
            parts.append(f"{row.name} x{variant[k] / nominal:.2f}" if nominal
                         else f"{row.name} {variant[k]:.3g}")
    return ", ".join(parts)
