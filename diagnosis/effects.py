"""The library of candidate effects, registered in :data:`REGISTRY`.

Slot names used here (a model supports an effect when it has all its slots; each slot is
added to, starting from its neutral value):

mechanics: ``mass`` [kg], ``viscous`` [N*s/m], ``coulomb_pos`` / ``coulomb_neg`` [N]
(friction level moving in + / - direction), ``stribeck_peak`` [N] (static minus Coulomb
level), ``stribeck_vs`` [m/s], ``force_offset`` [N] (a constant force opposing +x).
position sensor: ``sensor_offset`` [m], ``sensor_gain`` [-] (gain error, 0 = exact),
``sensor_tau`` [s] (first-order lag).
hydraulics (EHA rig): ``valve_tau`` [s], ``valve_dead_time`` [s], ``motor_tau`` [s],
``pump_leak`` / ``cyl_leak`` [m^3/(s*Pa)], ``air_fraction`` [-], ``check_crack`` [Pa],
``pipe_c1`` [Pa/(m^3/s)^1.75], ``pipe_c2`` [Pa/(m^3/s)^2], ``acc_precharge`` [Pa],
``acc_polytropic`` [-], ``rig_compliance`` [m/N].
data-sheet values (EHA rig), each a relative error [-] of the model's nominal value
(value*(1 + slot)): ``lh_rated_flow``, ``diff_rated_flow`` (at the valve's rated pressure
drop), ``pump_displacement``, ``dead_volume`` (per chamber, incl. hose), ``bulk_modulus``.

To add an effect: build an :class:`~diagnosis.model.Effect` and call
``REGISTRY.register(effect)``; every model with its slots then offers it as a candidate.
"""

from __future__ import annotations

from collections.abc import Mapping

from diagnosis.model import Effect, Param, Registry, Signature

REGISTRY = Registry()


def _simple(
    eid: str,
    title: str,
    slot: str,
    pname: str,
    unit: str,
    lo: float,
    hi: float,
    enters: str,
    regime: str,
    regressor: str,
    *,
    start: float = 0.0,
    starts: tuple[float, ...] = (),
    rank: int = 0,
    doc: str = "",
    scale: float = 0.0,
    restart_in_sets: bool = False,
) -> Effect:
    """An effect of one parameter that adds itself to one slot."""

    def contribute(v: Mapping[str, float]) -> Mapping[str, float]:
        return {slot: v[pname]}

    return REGISTRY.register(Effect(
        id=eid, title=title,
        params=(Param(pname, start, unit, lo, hi, doc, scale),),
        slots=frozenset({slot}), contribute=contribute, enters=enters,
        signature=Signature(regime, regressor), main=pname,
        starts=tuple({pname: s} for s in starts), rank=rank,
        restart_in_sets=restart_in_sets,
    ))


def _coulomb(v: Mapping[str, float]) -> Mapping[str, float]:
    return {"coulomb_pos": v["Fc"], "coulomb_neg": v["Fc"]}


REGISTRY.register(Effect(
    id="coulomb_friction", title="Coulomb friction",
    params=(Param("Fc", 0.0, "N", 0.0, 5000.0, "friction level while sliding"),),
    slots=frozenset({"coulomb_pos", "coulomb_neg"}), contribute=_coulomb,
    enters="force -= Fc*sign(v) (regularised with tanh(v/v_reg))",
    signature=Signature("velocity reversal / near-zero velocity", "sign(v)"), main="Fc",
))


def _stribeck(v: Mapping[str, float]) -> Mapping[str, float]:
    return {"coulomb_pos": v["Fc"], "coulomb_neg": v["Fc"],
            "stribeck_peak": v["Fs_minus_Fc"], "stribeck_vs": v["vs"]}


REGISTRY.register(Effect(
    id="stribeck_friction", title="Stribeck friction (Coulomb level with a static peak)",
    params=(
        Param("Fc", 0.0, "N", 0.0, 5000.0, "sliding friction level"),
        Param("Fs_minus_Fc", 0.0, "N", 0.0, 5000.0, "static (breakaway) minus sliding level"),
        Param("vs", 0.01, "m/s", 1e-4, 0.05,
              "Stribeck velocity (the low-speed range where friction falls to Fc)"),
    ),
    slots=frozenset({"coulomb_pos", "coulomb_neg", "stribeck_peak", "stribeck_vs"}),
    contribute=_stribeck,
    enters="force -= (Fc + (Fs-Fc)*exp(-(v/vs)^2))*sign(v)",
    signature=Signature("near-zero velocity, low speed band", "exp(-(v/vs)^2)*sign(v)"),
    main="Fs_minus_Fc",
    starts=({"vs": 0.002}, {"vs": 0.03}), rank=1,
))


def _asym(v: Mapping[str, float]) -> Mapping[str, float]:
    return {"coulomb_pos": v["Fc_pos"], "coulomb_neg": v["Fc_neg"]}


REGISTRY.register(Effect(
    id="asymmetric_friction", title="direction-dependent Coulomb friction",
    params=(
        Param("Fc_pos", 0.0, "N", 0.0, 5000.0, "friction level moving in +x"),
        Param("Fc_neg", 0.0, "N", 0.0, 5000.0, "friction level moving in -x"),
    ),
    slots=frozenset({"coulomb_pos", "coulomb_neg"}), contribute=_asym,
    enters="force -= Fc_pos for v > 0, += Fc_neg for v < 0 (tanh-regularised)",
    signature=Signature("one direction of motion", "sign(v), split by direction"),
    main="Fc_pos", rank=1,
))

_simple("viscous_friction", "viscous friction error", "viscous", "dFv", "N*s/m", -1e4, 1e5,
        "force -= dFv*v", "high speed band", "v", doc="viscous coefficient change",
        scale=100.0)
# the cost over dM need not be convex: a replay whose moving mass is a few times its own
# passes a resonance (the rig's tuning recordings of +75 kg: a local minimum at 15 kg,
# a ridge at 45 kg), so the fit also starts from larger masses; in a combination too,
# where the warm start from the single fits lies near that local minimum (the tuning
# recording of viscous friction +1875 N*s/m and +75 kg: from the singles' (282, -0.8) the
# pair ends at (984, 27 kg), held-out 0.595; from 100 kg at the truth, 0.355)
_simple("extra_mass", "extra moving mass", "mass", "dM", "kg", -50.0, 5000.0,
        "(M + dM)*a", "accelerating / decelerating", "a", doc="mass change",
        starts=(20.0, 100.0, 500.0), restart_in_sets=True)
_simple("force_offset", "force offset", "force_offset", "F0", "N", -5000.0, 5000.0,
        "force -= F0 (also at standstill)", "all, including standstill", "1",
        doc="constant force opposing +x", scale=10.0)
_simple("sensor_offset", "position sensor offset", "sensor_offset", "x0", "m", -0.05, 0.05,
        "x_meas = x + x0", "start-up / absolute-position dependent", "1")
_simple("sensor_gain", "position sensor gain error", "sensor_gain", "g", "-", -0.3, 0.3,
        "x_meas = (1 + g)*x", "large excursions", "x")
_simple("sensor_lag", "position sensor lag", "sensor_tau", "tau", "s", 0.0, 0.05,
        "first-order lag tau between x and x_meas", "accelerating / decelerating", "dx/dt",
        starts=(0.001, 0.01))
# hydraulic effects (EHA rig)
_simple("valve_lag", "valve lag", "valve_tau", "tau", "s", 0.0, 0.2,
        "first-order lag between valve current and opening", "around valve switching",
        "d(opening)/dt", starts=(0.005, 0.05))
_simple("valve_dead_time", "valve dead time", "valve_dead_time", "Td", "s", 0.0, 0.1,
        "valve opening delayed by Td", "around valve switching", "opening(t) - opening(t-Td)",
        starts=(0.005, 0.03))
_simple("motor_lag", "motor speed-loop lag", "motor_tau", "tau", "s", 0.0, 0.2,
        "first-order lag between speed request and motor speed", "accelerating / decelerating",
        "d(speed)/dt", starts=(0.005, 0.05))
_simple("pump_leakage", "pump leakage", "pump_leak", "k", "m^3/(s*Pa)", 0.0, 1e-9,
        "q_leak = k*(p_a - p_b) across the pump", "high pressure level, low speed", "dp")
_simple("cylinder_leakage", "cylinder cross-port leakage", "cyl_leak", "k", "m^3/(s*Pa)",
        0.0, 1e-9, "q = k*(p_pist - p_rod) across the piston", "holding load", "dp")
_simple("entrained_air", "entrained air (effective bulk modulus)", "air_fraction", "alpha",
        "-", 0.0, 0.2, "free air volume fraction at 1 bar lowers the bulk modulus",
        "low pressure level", "dp/dt at low p")
_simple("check_valve_cracking", "check-valve cracking pressure", "check_crack", "dp_crack",
        "Pa", 0.0, 1e6, "anti-cavitation check opens only above dp_crack",
        "low pressure, suction side", "pressure below tank")
REGISTRY.register(Effect(
    id="pipe_loss", title="pipe losses",
    params=(
        Param("c1", 0.0, "Pa/(m^3/s)^1.75", 0.0, 1e16, "turbulent (Blasius) coefficient",
              1e12),
        Param("c2", 0.0, "Pa/(m^3/s)^2", 0.0, 1e18, "quadratic (fittings) coefficient", 1e13),
    ),
    slots=frozenset({"pipe_c1", "pipe_c2"}),
    contribute=lambda v: {"pipe_c1": v["c1"], "pipe_c2": v["c2"]},
    enters="dp = c1*q^1.75 + c2*q^2 between pump and cylinder",
    signature=Signature("high flow (speed)", "q^1.75, q^2"), main="c2",
))
_simple("accumulator_precharge", "accumulator precharge error", "acc_precharge", "dp0", "Pa",
        -1e6, 1e6, "precharge pressure p0 + dp0", "low pressure level", "p_acc",
        doc="precharge change (at the precharge temperature)", scale=1e4)
_simple("accumulator_polytropic", "accumulator polytropic exponent error", "acc_polytropic",
        "dn", "-", -0.4, 0.4, "gas p*V^(n+dn) = const", "fast volume change", "dV/dt",
        doc="polytropic exponent change", scale=0.02)
_simple("rig_compliance", "compliance between rig and rod", "rig_compliance", "c", "m/N",
        0.0, 1e-5, "rod and crossbeam joined by a spring of 1/c (quasi-static): the position "
        "sensed on the crossbeam is c*F further out", "high load force, force transients",
        "F (dF/dt in the velocity)", doc="coupling compliance", scale=1e-8)
# data-sheet values: a nominal parameter of one component is the suspect (EHA rig). Each is
# a relative error of the model's own value (value*(1 + error)), so the bounds hold for any
# rig file; they allow what a catalogue value, a hose length, air or the oil's temperature
# plausibly hide.
_simple("lh_valve_rated_flow", "load-holding valves' rated flow (data sheet)",
        "lh_rated_flow", "flow_error", "-", -0.6, 0.6,
        "rated flow Qn*(1 + flow_error) of both load-holding valves at their rated pressure "
        "drop: q = Qn*(1 + flow_error)*opening*sqrt(dp/dp_n)",
        "high flow through an open LH valve", "(p_A - p_pist)/q^2",
        doc="relative error of the rated flow", scale=0.01)
_simple("diff_valve_rated_flow", "Diff valves' rated flow (data sheet)", "diff_rated_flow",
        "flow_error", "-", -0.6, 0.6,
        "rated flow Qn*(1 + flow_error) of both Diff valves at their rated pressure drop",
        "differential flow through an open Diff valve", "(p_acc - p_chamber)/q^2",
        doc="relative error of the rated flow", scale=0.01)
_simple("pump_displacement", "pump displacement (data sheet)", "pump_displacement",
        "displacement_error", "-", -0.2, 0.2,
        "pump flow D*(1 + displacement_error)*n, torque D*(1 + displacement_error)*dp/(2 pi)",
        "moving at speed", "motor speed (rod velocity per speed)",
        doc="relative error of the displacement", scale=0.01)
_simple("dead_volume", "chamber dead volume (data sheet and hose)", "dead_volume",
        "volume_error", "-", -0.6, 3.0,
        "chamber volume V0*(1 + volume_error) + A*x on both sides: hydraulic capacitance "
        "(V0*(1 + volume_error) + A*x)/beta", "pressure transients, the more so the emptier "
        "the chamber", "(dp/dt)*V0/(V0 + A*x)",
        doc="relative error of the dead volume per chamber (incl. hose)", scale=0.01)
_simple("bulk_modulus", "oil bulk modulus (data sheet)", "bulk_modulus", "modulus_error", "-",
        -0.6, 0.5, "effective bulk modulus beta*(1 + modulus_error) at every pressure",
        "pressure transients, at every pressure level", "dp/dt",
        doc="relative error of the effective bulk modulus", scale=0.01)
