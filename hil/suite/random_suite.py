"""The randomised suite: cases drawn anywhere in the operating range, on rig variants.

``python -m hil replay --suite random --seed N --n 200 [--rig FILE] [--rig-spread] --out DIR``
draws ``n`` cases with the seed ``N`` and writes them, with their seed and rig variants, to
``DIR/suite.toml`` (a suite file like the shipped one: replay it again with ``--suite
DIR/suite.toml``) before running them.

What is drawn (``numpy.random.default_rng(seed)``):

- half velocity reversals: |v0| in 20-150 mm/s (either sign), a constant rig force in
  -45...+45 kN;
- half force reversals: one of the four switches Q1->Q2, Q2->Q1, Q3->Q4, Q4->Q3, |v0| in
  35-150 mm/s, the force step 2*dF with dF = 0 (one case in five: the hysteresis must hold)
  or 1-10 kN, centred on the middle of the switch's hysteresis band;
- the start position anywhere the case's travel leaves clear of the stroke-end slow-down;
- with ``--rig-spread``, a rig variant per case (:mod:`hil.suite.spread`).

The expected quadrant sequence comes from the physics, as in the shipped suite: the load
pressure p_load = (F_friction(v) - F) / A_piston at rest and in motion, with the variant's
friction, against the controller's hysteresis thresholds. A velocity reversal whose load
pressure lies within :data:`MARGIN` of a threshold has no single right answer (the
hysteresis keeps whichever quadrant came first): it is drawn again.

Seeds: :data:`TUNING_SEEDS` may be used to tune the controller (leads, gains, bands);
:data:`EVALUATION_SEEDS` never are, and the figures reported for the controller's
generalisation (``bench/generalise.py``) are those of the evaluation seeds.

>>> text = draw_suite(5, 4)
>>> from hil.suite.cases import loads_suite
>>> s = loads_suite(text, "<random>")
>>> len(s.cases), dict(s.info)["seed"]
(4, 5)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.plant.params import RigParams, load_rig
from hil.suite.cases import DEFAULT_TIMING, Case, CaseSpec, Timing, case_lines
from hil.suite.spread import apply_variant, draw_variant, variant_label

__all__ = ["EVALUATION_SEEDS", "MARGIN", "TUNING_SEEDS", "draw_suite"]

#: seeds the controller's tuning may use
TUNING_SEEDS: tuple[int, ...] = (1, 2, 3)
#: seeds of the evaluation figures; never used for tuning
EVALUATION_SEEDS: tuple[int, ...] = (1001, 1002, 1003)
#: a velocity reversal's load pressure stays this far from every threshold [Pa]
MARGIN = 1.5e5
V_RANGE = (0.02, 0.15)  # [m/s] velocity reversals
V_RANGE_FR = (0.035, 0.15)  # [m/s] force reversals: above the switch's minimum velocity
F_RANGE = 45e3  # [N]
DF_RANGE = (1.0e3, 10.0e3)  # [N]
HOLD_SHARE = 0.2  # force reversals with dF = 0
CLEARANCE = 0.005  # [m] beyond the stroke-end slow-down
SWITCHES = (("Q1", "Q2", +1), ("Q2", "Q1", +1), ("Q3", "Q4", -1), ("Q4", "Q3", -1))
REST = {("Q1", "Q4"), ("Q3", "Q2"), ("Q3", "Q1")}


class _Physics:
    """What the expected sequence rests on: areas, friction and the controller's bands."""

    def __init__(self, rig: RigParams) -> None:
        from eha_ctrl.params import load_params

        p = load_params()
        q, sp = p.quadrant, p.supervisor
        self.area = rig.cylinder.area_piston
        self.fr = rig.friction
        self.ext = (q.ext_enter_q2, q.ext_return_q1)  # Q2 below the first, Q1 above the second
        self.ret = (q.ret_enter_q4, q.ret_return_q3)  # Q4 above the first, Q3 below the second
        self.x_lo = sp.x_min + sp.x_slow + CLEARANCE
        self.x_hi = sp.x_max - sp.x_slow - CLEARANCE

    def friction(self, v: float) -> float:
        fr = self.fr
        if v == 0.0:
            return 0.0
        return (fr.coulomb_pos if v > 0 else -fr.coulomb_neg) + fr.viscous * v

    def p_load(self, v: float, force: float) -> float:
        return (self.friction(v) - force) / self.area

    def quadrant(self, v: float, force: float) -> str | None:
        """The quadrant of travel at ``v`` under ``force``; None within MARGIN of a band."""
        ps = (self.p_load(v, force), self.p_load(0.0, force))  # in motion and at rest
        if v > 0:
            enter, back = self.ext
            if all(p < enter - MARGIN for p in ps):
                return "Q2"
            if all(p > back + MARGIN for p in ps):
                return "Q1"
            return None
        enter, back = self.ret
        if all(p > enter + MARGIN for p in ps):
            return "Q4"
        if all(p < back - MARGIN for p in ps):
            return "Q3"
        return None

    def band_middle(self, v: float) -> float:
        lo, hi = self.ext if v > 0 else self.ret
        return 0.5 * (lo + hi)


def _excursion(spec: CaseSpec, timing: Timing, dt: float = 1e-3) -> tuple[float, float]:
    """(lowest, highest) rod position of the case relative to its start [m]."""
    case = Case(spec, timing)
    n = int(round(case.duration / dt))
    x = np.cumsum([case.velocity(k * dt) for k in range(n)]) * dt
    return float(min(0.0, x.min())), float(max(0.0, x.max()))


def _place(rng: np.random.Generator, spec: dict[str, Any], timing: Timing,
           phys: _Physics) -> float | None:
    """A start position [m] that keeps the case clear of both stroke ends (None: none)."""
    lo, hi = _excursion(CaseSpec(**{**spec, "x0": 0.0}), timing)
    a, b = phys.x_lo - lo, phys.x_hi - hi
    if a > b:
        return None
    return round(float(rng.uniform(a, b)), 4)


def _velocity_reversal(rng: np.random.Generator, i: int, seed: int, timing: Timing,
                       phys: _Physics) -> dict[str, Any] | None:
    v0 = float(rng.uniform(*V_RANGE)) * (1 if rng.random() < 0.5 else -1)
    force = float(rng.uniform(-F_RANGE, F_RANGE))
    v0, force = round(v0, 4), round(force, -1)
    first, second = phys.quadrant(v0, force), phys.quadrant(-v0, force)
    if first is None or second is None:
        return None
    seq = (first, second)
    spec = dict(name=f"r{seed}_{i:03d}_vr_F{force / 1e3:+.1f}kN_v{v0 * 1e3:+.0f}",
                group="vr_ext_first" if v0 > 0 else "vr_ret_first", kind="velocity_reversal",
                v0=v0, force=force, f_mean=0.0, df=0.0, df_sign=1.0, x0=0.0, expected=seq,
                rest=seq in REST)
    x0 = _place(rng, spec, timing, phys)
    return None if x0 is None else {**spec, "x0": x0}


def _force_reversal(rng: np.random.Generator, i: int, seed: int, timing: Timing,
                    phys: _Physics) -> dict[str, Any] | None:
    a, b, d = SWITCHES[int(rng.integers(len(SWITCHES)))]
    v0 = round(d * float(rng.uniform(*V_RANGE_FR)), 4)
    df = 0.0 if rng.random() < HOLD_SHARE else round(float(rng.uniform(*DF_RANGE)), -1)
    f_mean = round(phys.friction(v0) - phys.area * phys.band_middle(v0), 1)
    # p_load = (F_fric - F)/A: a falling p_load needs a rising force
    sign = 1.0 if (a, b) in (("Q1", "Q2"), ("Q4", "Q3")) else -1.0
    spec = dict(name=f"r{seed}_{i:03d}_fr_{a}-{b}_v{v0 * 1e3:+.0f}_dF{df / 1e3:.1f}",
                group=f"fr_{a}-{b}", kind="force_reversal", v0=v0, force=0.0, f_mean=f_mean,
                df=df, df_sign=sign, x0=0.0, expected=(a, b) if df > 0 else (a,), rest=False)
    x0 = _place(rng, spec, timing, phys)
    return None if x0 is None else {**spec, "x0": x0}


def draw_suite(seed: int, n: int, *, rig: RigParams | None = None,
               rig_spread: bool = False) -> str:
    """TOML text of ``n`` cases drawn with ``seed`` on ``rig`` (default: the reference rig),
    each on a rig variant of its own with ``rig_spread``."""
    base = rig if rig is not None else load_rig()
    rng = np.random.default_rng(seed)
    timing = Timing(**DEFAULT_TIMING)
    lines = [f"# Randomised suite: seed {seed}, {n} cases"
             + (", a rig variant per case" if rig_spread else "")
             + " (hil.suite.random_suite).", 'name = "random"', f"seed = {seed}",
             f"rig_spread = {'true' if rig_spread else 'false'}", "", "[timing]"]
    lines += [f"{k} = {v!r}" for k, v in DEFAULT_TIMING.items()]
    i = 0
    while i < n:
        variant = draw_variant(rng, base) if rig_spread else {}
        phys = _Physics(apply_variant(base, variant) if variant else base)
        draw = _velocity_reversal if rng.random() < 0.5 else _force_reversal
        spec = draw(rng, i, seed, timing, phys)
        if spec is None:
            continue
        lines += case_lines(spec)
        if variant:
            lines += ["", "[case.rig]", f"# {variant_label(base, variant)}"]
            lines += [f'"{k}" = {v!r}' for k, v in variant.items()]
        i += 1
    return "\n".join(lines) + "\n"
