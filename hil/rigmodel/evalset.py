"""The evaluation set of the rig diagnosis: concealed-effect recordings no test and no
threshold of the selection rule was chosen on.

The selection rule's margins were set looking at the test recordings (seeds 3, 4, 11-13,
21 and the profiles of ``tests/diagnose``) and at :data:`TUNING` (the recordings below on
seeds 101-200 and 301-302, every effect 25 % larger): that is the *tuning* set. The
recordings here use other seeds (201-300, 401-402), other sizes of every effect and pairs
no test has, and the diagnosis runs with the whole library (every supported effect, up to
pairs): that is the *evaluation* set, run by ``bench/diagnose.py`` and reported as
measured, never tuned on.

The same recordings on seeds 101-142 (:data:`SPENT_SEEDS`) were the evaluation set once;
their results chose two rules (the resolution floor of a pure delay, the initial
accumulator pressure as a nuisance of every fit), so they are tuning data now.

The truth is the rig plant in full rig mode (:func:`hil.rigmodel.model.synthesise_rig`:
drives, load rig and its force control, sensor noise and quantisation), replayed by the
diagnosis in ``measured`` mode. In the first 23 recordings it is the same plant code,
step and integrator as the model. The ``acquired`` ones (seeds 251 and up) come from a
truth that is not the model's run (:class:`hil.rigmodel.model.Acquisition`: the plant's
equations integrated by scipy's Radau at rtol 1e-6 at four times the recording's rate,
pressure sensors of 1.5 kHz bandwidth, +-50 us sampling jitter, then the sensors' noise
and quantisation); they are diagnosed with the rig file that states their transmitters'
bandwidth (:meth:`hil.rigmodel.model.Acquisition.rig_file`), as a user's rig file states
the data sheet's.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from diagnosis.diagnosis import diagnose
from diagnosis.effects import REGISTRY
from diagnosis.inputs import shifted
from eha_ctrl import paramfile
from hil.rigmodel.model import Acquisition, RigModel, RigProfile, synthesise_rig

#: Diff_rod open under a pushing force: the differential flow passes the accumulator
DIFF_ROD = RigProfile(diff_rod=True, speed=450.0, speed_frequency=0.2, force=-6000.0,
                      force_amplitude=3000.0, x0=0.05, p_acc0=5e5)
#: as DIFF_ROD with the load swinging from -11.5 to -1.5 kN
LOAD_SWING = RigProfile(diff_rod=True, speed=450.0, speed_frequency=0.2, force=-6500.0,
                        force_amplitude=5000.0, x0=0.05, p_acc0=5e5)
#: both LH valves closed for the second half of every second
SWITCHING = RigProfile(valve_period=1.0)
#: a faster, larger sine: accelerations and flows for the mass, volume and pipe terms
FAST_SINE = RigProfile(speed=300.0, speed_frequency=0.8)
#: Diff_rod switching under a pushing force, Diff_pist under a pulling one (each the valve
#: of the low-pressure side; closed for half of every second while extending): extending
#: 0-2 s and 4-6 s of a 6 s recording, so that the held-out part switches too
DIFF_ROD_SWITCHING = RigProfile(speed=450.0, speed_frequency=0.25, force=-6000.0,
                                force_amplitude=3000.0, x0=0.05, p_acc0=5e5,
                                diff_switching="rod")
DIFF_PIST_SWITCHING = RigProfile(speed=450.0, speed_frequency=0.25, force=6000.0,
                                 force_amplitude=3000.0, x0=0.05, p_acc0=5e5,
                                 diff_switching="pist")
KINDS = ("clean", "single", "pair", "outside")
#: the seeds of an earlier evaluation set whose results chose rules: tuning data now
SPENT_SEEDS = frozenset(range(101, 143))


@dataclass(frozen=True)
class Concealed:
    """One recording: the truth's rig keys scaled (``factors``) or added to (``adds``),
    its position sensor (offset, gain error, lag), a recorded input corrupted after the
    run (channel -> (gain error, offset, delay) as :func:`diagnosis.inputs.shifted`
    undoes it), and what the diagnosis must find (effect id -> its main parameter)."""

    name: str
    kind: str
    expect: Mapping[str, float] = field(default_factory=dict)
    factors: Mapping[str, float] = field(default_factory=dict)
    adds: Mapping[str, float] = field(default_factory=dict)
    sensor: tuple[float, float, float] = (0.0, 0.0, 0.0)
    corrupt: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    profile: RigProfile = field(default_factory=RigProfile)
    duration: float = 3.0
    seed: int = 201
    #: a truth that is not the model's run (None: the plant at the recording's rate)
    acquisition: Acquisition | None = None

    def recording(self, model: RigModel) -> Any:
        flat = paramfile.flatten(model.rig)
        changes = {k: flat[k] * f for k, f in self.factors.items()}
        changes.update({k: flat[k] + a for k, a in self.adds.items()})
        rec = synthesise_rig(changes, duration=self.duration, seed=self.seed,
                             profile=self.profile, sensor=self.sensor,
                             acquisition=self.acquisition)
        for ch, (g, o, d) in self.corrupt.items():
            # the recording holds what, corrected by (g, o, d), gives the true input
            early = shifted(rec, ch, 0.0, 0.0, -d)  # u_true(t + d)
            rec = rec.with_channels({ch: (early - o) / (1.0 + g)}, {ch: rec.units[ch]})
        return rec


def _c(name: str, kind: str, **kw: Any) -> Concealed:
    return Concealed(name, kind, **kw)


def _a(name: str, kind: str, **kw: Any) -> Concealed:
    """An acquired recording: the truth is not the model's run."""
    return Concealed(name, kind, acquisition=Acquisition(), **kw)


#: both directions of the Coulomb friction: an added value raises it alike
_COULOMB = ("friction.coulomb_pos", "friction.coulomb_neg")


def _added(name: str, effect: str, keys: str | tuple[str, ...], value: float,
           acquired: bool = False, **kw: Any) -> Concealed:
    """A single: ``value`` added to the truth's rig key(s) ``keys``, and ``effect`` with
    that main parameter to find."""
    make = _a if acquired else _c
    names = (keys,) if isinstance(keys, str) else keys
    return make(name, "single", expect={effect: value}, adds=dict.fromkeys(names, value), **kw)


#: the position sensor's (offset, gain error, lag) and the effect of each
_SENSOR_EFFECTS = ("sensor_offset", "sensor_gain", "sensor_lag")


def _sensed(name: str, effect: str, value: float, acquired: bool = False,
            **kw: Any) -> Concealed:
    """A single: the position sensor with ``value`` of one of its errors
    (:data:`_SENSOR_EFFECTS`), and ``effect`` with that value to find."""
    make = _a if acquired else _c
    sensor = tuple(value if e == effect else 0.0 for e in _SENSOR_EFFECTS)
    return make(name, "single", expect={effect: value}, sensor=sensor, **kw)


_INPUT_ERRORS = ("gain", "offset", "delay")


def _input(name: str, channel: str, error: str, value: float, acquired: bool = False,
           **kw: Any) -> Concealed:
    """A single: the recorded input ``channel`` corrupted by one ``error`` of
    :data:`_INPUT_ERRORS` of ``value`` (as :func:`diagnosis.inputs.shifted` undoes it), and
    the effect ``input_<error>:<channel>`` with that value to find."""
    corrupt = tuple(value if e == error else 0.0 for e in _INPUT_ERRORS)
    make = _a if acquired else _c
    return make(name, "single", expect={f"input_{error}:{channel}": value},
                corrupt={channel: corrupt}, **kw)


EVALUATION: tuple[Concealed, ...] = (
    # clean: nothing to find
    _c("clean, sine", "clean", seed=201),
    _c("clean, sine", "clean", seed=202),
    _c("clean, Diff_rod", "clean", profile=DIFF_ROD, duration=5.0, seed=203),
    _c("clean, load swing", "clean", profile=LOAD_SWING, duration=5.0, seed=204),
    _c("clean, valves switching", "clean", profile=SWITCHING, seed=205),
    _c("clean, fast sine", "clean", profile=RigProfile(speed=300.0, speed_frequency=0.8),
       seed=206),
    # one effect each
    _added("Coulomb +200 N", "coulomb_friction", _COULOMB, 200.0, seed=211),
    _added("force offset 150 N", "force_offset", "cylinder.force_offset", 150.0, seed=212),
    _added("viscous +1500", "viscous_friction", "friction.viscous", 1500.0, seed=213),
    _added("pump leakage +2.5e-12", "pump_leakage", "pump.leakage", 2.5e-12, seed=214),
    _added("air 0.3 %", "entrained_air", "oil.air_fraction", 0.003, seed=215),
    _added("valve lag +15 ms", "valve_lag", "lh_valve.time_constant", 0.015, profile=SWITCHING,
           seed=216),
    _added("precharge +0.4 bar", "accumulator_precharge", "accumulator.precharge", 0.4e5,
           profile=DIFF_ROD, duration=5.0, seed=217),
    _added("compliance 25 N/um", "rig_compliance", "rig.compliance", 4e-8, profile=LOAD_SWING,
           duration=5.0, seed=218),
    _c("LH rated flow x0.8", "single", expect={"lh_valve_rated_flow": -0.2},
       factors={"lh_valve.rated_flow": 0.8}, seed=219),
    _c("displacement x1.04", "single", expect={"pump_displacement": 0.04},
       factors={"pump.displacement": 1.04}, seed=220),
    _c("bulk modulus x0.8", "single", expect={"bulk_modulus": -0.2},
       factors={"oil.bulk_modulus": 0.8}, seed=221),
    _input("load cell 4 % low", "f_lc", "gain", 0.04, seed=222),
    _sensed("position sensor lag 4 ms", "sensor_lag", 0.004, seed=223),
    # two effects
    _c("Coulomb +200 N and pump leakage", "pair",
       expect={"coulomb_friction": 200.0, "pump_leakage": 2.5e-12},
       adds={"friction.coulomb_pos": 200.0, "friction.coulomb_neg": 200.0,
             "pump.leakage": 2.5e-12}, seed=231),
    _c("air and LH rated flow", "pair",
       expect={"entrained_air": 0.003, "lh_valve_rated_flow": -0.2},
       adds={"oil.air_fraction": 0.003}, factors={"lh_valve.rated_flow": 0.8}, seed=232),
    # outside the library
    _c("LH cracking current 0.3 -> 0.6 A", "outside",
       adds={"lh_valve.current_crack": 0.3}, profile=SWITCHING, seed=241),
    _c("pump external leakage 3e-13", "outside", adds={"pump.leakage_external": 3e-13},
       seed=242),
    # acquired: the same kinds from a truth that is not the model's run
    _a("acquired, clean, sine", "clean", seed=251),
    _a("acquired, clean, Diff_rod", "clean", profile=DIFF_ROD, duration=5.0, seed=252),
    _a("acquired, clean, valves switching", "clean", profile=SWITCHING, seed=253),
    _a("acquired, clean, fast sine", "clean",
       profile=RigProfile(speed=300.0, speed_frequency=0.8), seed=254),
    _added("acquired, Coulomb +150 N", "coulomb_friction", _COULOMB, 150.0, acquired=True,
           seed=255),
    _added("acquired, pump leakage +2e-12", "pump_leakage", "pump.leakage", 2e-12, acquired=True,
           seed=256),
    _added("acquired, air 0.4 %", "entrained_air", "oil.air_fraction", 0.004, acquired=True,
           seed=257),
    _input("acquired, load cell 3 % high", "f_lc", "gain", -0.03, seed=258, acquired=True),
    _a("acquired, LH rated flow x0.75", "single", expect={"lh_valve_rated_flow": -0.25},
       factors={"lh_valve.rated_flow": 0.75}, seed=259),
    _added("acquired, viscous +2000", "viscous_friction", "friction.viscous", 2000.0,
           acquired=True, seed=260),
    _added("acquired, force offset -120 N", "force_offset", "cylinder.force_offset", -120.0,
           acquired=True, seed=261),
    _a("acquired, bulk modulus x0.75", "single", expect={"bulk_modulus": -0.25},
       factors={"oil.bulk_modulus": 0.75}, seed=262),
    _added("acquired, valve lag +20 ms", "valve_lag", "lh_valve.time_constant", 0.02,
           acquired=True, profile=SWITCHING, seed=263),
    _sensed("acquired, position sensor lag 5 ms", "sensor_lag", 0.005, acquired=True, seed=264),
    _a("acquired, Coulomb +150 N and air 0.4 %", "pair",
       expect={"coulomb_friction": 150.0, "entrained_air": 0.004},
       adds={"friction.coulomb_pos": 150.0, "friction.coulomb_neg": 150.0,
             "oil.air_fraction": 0.004}, seed=265),
    _a("acquired, viscous +2000 and pump leakage +2e-12", "pair",
       expect={"viscous_friction": 2000.0, "pump_leakage": 2e-12},
       adds={"friction.viscous": 2000.0, "pump.leakage": 2e-12}, seed=266),
    _a("acquired, pump external leakage 4e-13", "outside",
       adds={"pump.leakage_external": 4e-13}, seed=267),
    # the rest of the library once each, more pairs and truths outside it (seeds 271-299)
    _added("Stribeck peak +300 N", "stribeck_friction", "friction.stribeck", 300.0, seed=271),
    _added("Coulomb +250 N extending only", "asymmetric_friction", "friction.coulomb_pos", 250.0,
           seed=272),
    _added("extra mass +60 kg", "extra_mass", "cylinder.piston_mass", 60.0, profile=FAST_SINE,
           seed=273),
    _sensed("position sensor offset +2 mm", "sensor_offset", 0.002, seed=274),
    _sensed("position sensor gain +3 %", "sensor_gain", 0.03, seed=275),
    _added("cylinder leakage 2e-12", "cylinder_leakage", "cylinder.leakage", 2e-12, seed=276),
    _added("check-valve cracking +0.5 bar", "check_valve_cracking", "check_valve.cracking", 0.5e5,
           seed=277),
    _added("pipe loss 3e13", "pipe_loss", "cylinder.hose_c2", 3e13, profile=FAST_SINE, seed=278),
    _added("polytropic exponent -0.2", "accumulator_polytropic", "accumulator.polytropic", -0.2,
           profile=DIFF_ROD, duration=5.0, seed=279),
    _c("dead volume x1.5", "single", expect={"dead_volume": 0.5},
       factors={"cylinder.dead_volume": 1.5}, profile=FAST_SINE, seed=280),
    _c("Diff valve rated flow x0.7", "single", expect={"diff_valve_rated_flow": -0.3},
       factors={"diff_valve.rated_flow": 0.7}, profile=DIFF_ROD, duration=5.0, seed=281),
    _input("motor speed recorded 3 % high", "speed", "gain", 0.03, seed=282),
    _input("motor speed offset 5 rad/s", "speed", "offset", 5.0, seed=283),
    _input("motor speed recorded 5 ms late", "speed", "delay", -0.005, seed=284),
    _input("load cell offset 200 N", "f_lc", "offset", 200.0, seed=285),
    _input("load cell recorded 5 ms late", "f_lc", "delay", -0.005, seed=286),
    _input("LH_pist current 10 % high", "i_lh_pist", "gain", 0.1, profile=SWITCHING, seed=287),
    _input("LH_pist current offset 0.1 A", "i_lh_pist", "offset", 0.1, profile=SWITCHING, seed=288),
    _input("LH_pist current recorded 10 ms late", "i_lh_pist", "delay", -0.01,
           profile=SWITCHING, seed=289),
    _input("LH_rod current 10 % high", "i_lh_rod", "gain", 0.1, profile=SWITCHING, seed=290),
    _input("LH_rod current offset 0.1 A", "i_lh_rod", "offset", 0.1, profile=SWITCHING, seed=291),
    _input("LH_rod current recorded 10 ms late", "i_lh_rod", "delay", -0.01,
           profile=SWITCHING, seed=292),
    _c("viscous +1500 and extra mass +60 kg", "pair",
       expect={"viscous_friction": 1500.0, "extra_mass": 60.0},
       adds={"friction.viscous": 1500.0, "cylinder.piston_mass": 60.0}, profile=FAST_SINE,
       seed=293),
    _c("force offset 150 N and valve lag +15 ms", "pair",
       expect={"force_offset": 150.0, "valve_lag": 0.015},
       adds={"cylinder.force_offset": 150.0, "lh_valve.time_constant": 0.015},
       profile=SWITCHING, seed=294),
    _c("Coulomb +200 N and position sensor gain +3 %", "pair",
       expect={"coulomb_friction": 200.0, "sensor_gain": 0.03},
       adds={"friction.coulomb_pos": 200.0, "friction.coulomb_neg": 200.0},
       sensor=(0.0, 0.03, 0.0), seed=295),
    _c("precharge +0.4 bar and viscous +1500", "pair",
       expect={"accumulator_precharge": 0.4e5, "viscous_friction": 1500.0},
       adds={"accumulator.precharge": 0.4e5, "friction.viscous": 1500.0}, profile=DIFF_ROD,
       duration=5.0, seed=296),
    _a("acquired, pump leakage +2e-12 and bulk modulus x0.8", "pair",
       expect={"pump_leakage": 2e-12, "bulk_modulus": -0.2},
       adds={"pump.leakage": 2e-12}, factors={"oil.bulk_modulus": 0.8}, seed=297),
    _a("acquired, Stribeck peak +300 N and displacement x1.04", "pair",
       expect={"stribeck_friction": 300.0, "pump_displacement": 0.04},
       adds={"friction.stribeck": 300.0}, factors={"pump.displacement": 1.04}, seed=298),
    _c("LH valve closed leakage 5e-13", "outside", adds={"lh_valve.leakage": 5e-13},
       profile=SWITCHING, seed=299),
    _a("acquired, accumulator gas volume x0.6", "outside",
       factors={"accumulator.gas_volume": 0.6}, profile=DIFF_ROD, duration=5.0, seed=300),
    # the Diff valves' recorded states (seeds 401-402: the tuning copies take 301-302)
    _input("Diff_rod state recorded 10 ms late", "diff_rod", "delay", -0.01,
           profile=DIFF_ROD_SWITCHING, duration=6.0, seed=401),
    _input("Diff_pist state recorded 10 ms late", "diff_pist", "delay", -0.01,
           profile=DIFF_PIST_SWITCHING, duration=6.0, seed=402),
)


#: how much larger every concealed effect is in the tuning set than in the evaluation set
TUNING_SCALE = 1.25
#: the tuning set's seeds are the evaluation set's less this (seeds 101-200, 301-302)
TUNING_SEED_SHIFT = 100


def _tuning_copy(entry: Concealed) -> Concealed:
    """``entry`` on another seed with every concealed effect ``TUNING_SCALE`` times as large
    (a factor f becomes 1 + s (f - 1)); what to find scales with it."""
    s = TUNING_SCALE
    return replace(
        entry, name=f"{entry.name}, x{s:g} (tuning)", seed=entry.seed - TUNING_SEED_SHIFT,
        expect={k: s * v for k, v in entry.expect.items()},
        factors={k: 1.0 + s * (f - 1.0) for k, f in entry.factors.items()},
        adds={k: s * a for k, a in entry.adds.items()},
        sensor=(s * entry.sensor[0], s * entry.sensor[1], s * entry.sensor[2]),
        corrupt={k: (s * g, s * o, s * d) for k, (g, o, d) in entry.corrupt.items()})


#: The tuning set of the selection rule: the evaluation set's recordings on other seeds
#: (101-200 and 301-302, the spent seeds among them) with every effect 25 % larger. Rules
#: and margins are chosen on these; the evaluation set is only measured.
TUNING: tuple[Concealed, ...] = tuple(_tuning_copy(e) for e in EVALUATION)


def run(entry: Concealed, model: RigModel, workers: int | None = None) -> dict[str, Any]:
    """Diagnose one recording with the whole library (up to pairs); the verdict.

    An acquired recording is diagnosed with the rig file its rig's data sheet gives: the
    pressure transmitters' bandwidth of its acquisition (``sensors.pressure_bandwidth``).
    """
    rec = entry.recording(model)
    if entry.acquisition is not None:
        model = replace(model, rig=entry.acquisition.rig_file(model.rig))
    t0 = time.perf_counter()
    d = diagnose(model, rec, max_effects=2, workers=workers)
    wall = time.perf_counter() - t0
    chosen = d.selection.chosen
    named = set(chosen.ids)
    params = {}
    for eid, truth in entry.expect.items():
        if eid in named:
            got = chosen.values[eid][REGISTRY.get(eid).main]
            params[eid] = {"truth": truth, "found": got,
                           "within_15_pct": abs(got - truth) <= 0.15 * abs(truth)}
    return {
        "name": entry.name, "kind": entry.kind, "seed": entry.seed,
        "acquired": entry.acquisition is not None,
        "expected": sorted(entry.expect), "named": sorted(named),
        "alternatives": [sorted(a.ids) for a in d.selection.alternatives],
        "right_set": named == set(entry.expect),
        "right_set_among_equals": named == set(entry.expect) or any(
            set(a.ids) == set(entry.expect) for a in d.selection.alternatives),
        "params": params,
        "unexplained": [u["channel"] for u in d.unexplained],
        "before": dict(d.before.errors), "after": dict(d.after.errors),
        "wall_s": round(wall, 1),
    }


def rates(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The figures of the evaluation set: right set, parameters, clean claims, outside.

    ``right_set_among_equals_pct`` counts a recording whose true set is named or listed as
    an equally supported alternative (the recording cannot tell the two apart, e.g.
    friction when extending only and a Coulomb level plus a constant force while moving):
    a user reads both. ``right_set_pct`` is the strict figure, the named set alone.
    """
    inside = [r for r in results if r["kind"] != "outside"]
    params = [p for r in inside for p in r["params"].values()]
    expected = sum(len(r["expected"]) for r in inside)
    outside = [r for r in results if r["kind"] == "outside"]
    return {
        "recordings": len(results),
        "right_set_pct": 100.0 * sum(r["right_set"] for r in inside) / max(len(inside), 1),
        "right_set_among_equals_pct": 100.0 * sum(r["right_set_among_equals"] for r in inside)
        / max(len(inside), 1),
        "param_within_15_pct": 100.0 * sum(p["within_15_pct"] for p in params)
        / max(expected, 1),
        "clean_claims": sum(bool(r["named"]) for r in results if r["kind"] == "clean"),
        "unexplained_reported_pct": 100.0 * sum(bool(r["unexplained"]) for r in outside)
        / max(len(outside), 1),
        "wall_s": round(sum(r["wall_s"] for r in results), 1),
    }
