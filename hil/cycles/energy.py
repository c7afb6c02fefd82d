"""Energy analysis of an EHA: boundary energies, efficiencies, dissipation ratio, losses.

The EHA is a system with three boundaries (paper 002, Eqs. 4.2-4.5):

* the cylinder rod, ``E_mech = integral of F*v dt`` with F the force the load puts on the
  rod [N] (+ = pulling it out) and v the rod velocity [m/s] (+ = extending): positive when
  the load drives the cylinder (energy enters the EHA), negative when the EHA does work;
* the DC side of the power supply, ``E_elec = integral of U*I dt`` (positive = drawn);
* the accumulator, ``E_acc = integral of Q_acc*p_acc dt`` with Q_acc the flow the
  accumulator delivers into the circuit. The paper estimates it from the rod velocity as
  ``Q_acc = (A_pist - A_ann)*v``; the simulated rig also gives the true flow.

Each boundary's power is split sample by sample into the positive part (input) and the
negative part (output) and both are summed separately, as the paper does. Negative values
exit the system. With ``sum`` meaning the net of a boundary:

* ``eta1 = |E_cyl,out| / (sum E_elec + sum E_acc)``
* ``eta2 = 1 - E_loss / (E_elec,in + E_acc,in + E_cyl,in)``
* ``DR = E_loss / (|E_cyl,out| + E_cyl,in)`` (dissipation ratio; smaller is better)

Paper 002, Table 4.1, checked against these definitions (tests/energy): eta1 and DR follow
from the printed energies within rounding in all nine columns, and E_loss equals the net of
the printed boundary energies within 0.15 kJ. eta2 does not: computed from the printed
columns it comes out 0.3-1.0 points below the printed value in every column. The table
lists the accumulator only as a net sum, while eta2 needs its gross input E_acc,in; an
input of 0.01-2.9 kJ (depending on the column) reproduces the printed eta2 exactly. So the
eta2 row is consistent with the definition, but not with the columns as printed.

>>> e = CycleEnergies(cyl_in=113.8e3, cyl_out=-144.3e3, elec_in=237.2e3,
...                   elec_out=-53.9e3, acc_in=0.0, acc_out=-0.88e3, loss=151.8e3)
>>> round(eta1(e) * 100, 1), round(dissipation_ratio(e), 2)
(79.1, 0.59)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hil.plant.params import RigParams

__all__ = [
    "BoundaryEnergy",
    "CycleEnergies",
    "LOSS_GROUPS",
    "RIG_LOSS_GROUPS",
    "accumulator_flow_estimate",
    "boundary_energy",
    "cycle_energies",
    "dissipation_ratio",
    "eta1",
    "eha_loss",
    "eha_stored_energy",
    "eta2",
    "loss_breakdown",
    "rig_loss",
    "run_energies",
    "trace_energies",
    "quasi_stationary_efficiency",
]


@dataclass(frozen=True)
class BoundaryEnergy:
    """Energy through one boundary, split by the sign of the power sample by sample."""

    inp: float  # [J] >= 0, entering the system
    out: float  # [J] <= 0, leaving the system

    @property
    def net(self) -> float:
        """inp + out [J]."""
        return self.inp + self.out


def _check_series(name: str, a: np.ndarray, n: int) -> None:
    if a.ndim != 1 or a.shape[0] != n:
        raise ValueError(f"{name}: expected a 1-D array of length {n}, but got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: expected finite values, but got NaN or inf")


def boundary_energy(t: np.ndarray, power: np.ndarray) -> BoundaryEnergy:
    """Sum the positive and negative parts of ``power`` [W] over time ``t`` [s] separately.

    Each sample's power is multiplied by the time step that ends at it (the first sample
    takes the second step), as the paper does ("power at each sample times the time
    difference between samples").

    >>> be = boundary_energy(np.array([0.0, 1.0, 2.0, 3.0]), np.array([5.0, 5.0, -2.0, -2.0]))
    >>> be.inp, be.out
    (10.0, -4.0)
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(power, dtype=float)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"t [s]: expected a 1-D array of at least 2 samples, but got {t.shape}")
    _check_series("power [W]", p, t.shape[0])
    dt = np.diff(t)
    if (dt <= 0).any():
        raise ValueError("t [s]: expected strictly increasing times, but got a step <= 0")
    dt = np.concatenate(([dt[0]], dt))
    e = p * dt
    return BoundaryEnergy(float(e[e > 0].sum()), float(e[e < 0].sum()))


def accumulator_flow_estimate(rig: RigParams, v: np.ndarray) -> np.ndarray:
    """The paper's estimate of the flow out of the accumulator [m^3/s]: (A_pist - A_ann)*v.

    Extending (v > 0) the accumulator supplies the differential volume, retracting it takes
    it back.
    """
    c = rig.cylinder
    return (c.area_piston - c.area_annulus) * np.asarray(v, dtype=float)


@dataclass(frozen=True)
class CycleEnergies:
    """Energies of one actuator over one cycle [J] (Table 4.1 layout; outputs <= 0)."""

    cyl_in: float
    cyl_out: float
    elec_in: float
    elec_out: float
    acc_in: float
    acc_out: float
    loss: float  # dissipated [J]; for a closed cycle the net of all boundaries

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"{f.name} [J]: expected a finite number, but got {v}")
        for name in ("cyl_in", "elec_in", "acc_in"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} [J]: expected >= 0, but got {getattr(self, name)}")
        for name in ("cyl_out", "elec_out", "acc_out"):
            if getattr(self, name) > 0:
                raise ValueError(f"{name} [J]: expected <= 0, but got {getattr(self, name)}")

    @property
    def acc_net(self) -> float:
        return self.acc_in + self.acc_out

    @property
    def elec_net(self) -> float:
        return self.elec_in + self.elec_out

    @property
    def boundary_sum(self) -> float:
        """Net energy that stayed in the EHA [J] (= loss + change of stored energy)."""
        return self.cyl_in + self.cyl_out + self.elec_net + self.acc_net

    def as_dict(self) -> dict[str, float]:
        """All fields and the three figures of merit (energies in [J])."""
        d = {f.name: float(getattr(self, f.name)) for f in fields(self)}
        d.update(eta1=eta1(self), eta2=eta2(self), dr=dissipation_ratio(self))
        return d


def eta1(e: CycleEnergies) -> float:
    """|E_cyl,out| / (sum E_elec + sum E_acc) [-]; nan if the denominator is not > 0."""
    den = e.elec_net + e.acc_net
    return abs(e.cyl_out) / den if den > 0 else math.nan


def eta2(e: CycleEnergies) -> float:
    """1 - E_loss / (E_elec,in + E_acc,in + E_cyl,in) [-]."""
    den = e.elec_in + e.acc_in + e.cyl_in
    return 1.0 - e.loss / den if den > 0 else math.nan


def dissipation_ratio(e: CycleEnergies) -> float:
    """E_loss / (|E_cyl,out| + E_cyl,in) [-]; smaller is better, may exceed 1."""
    den = abs(e.cyl_out) + e.cyl_in
    return e.loss / den if den > 0 else math.nan


def cycle_energies(
    t: np.ndarray,
    force: np.ndarray,
    v: np.ndarray,
    u_dc: np.ndarray,
    i_dc: np.ndarray,
    p_acc: np.ndarray,
    q_acc: np.ndarray,
    *,
    stored_change: float,
) -> CycleEnergies:
    """Boundary energies of a run from its time series.

    Parameters
    ----------
    t: sample times [s]. force: load force on the rod [N], + = pulling it out.
    v: rod velocity [m/s], + = extending. u_dc, i_dc: DC voltage [V] and current [A].
    p_acc: accumulator pressure [Pa]. q_acc: flow out of the accumulator into the
    circuit [m^3/s] (estimate or true). stored_change: energy stored inside the boundaries
    at the end minus at the start [J] (kinetic, compression, rotor); 0.0 for a closed cycle
    when it is not known. The loss is the boundary sum minus ``stored_change``.
    """
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    arrays = {"force [N]": force, "v [m/s]": v, "u_dc [V]": u_dc, "i_dc [A]": i_dc,
              "p_acc [Pa]": p_acc, "q_acc [m^3/s]": q_acc}
    arr = {k: np.asarray(a, dtype=float) for k, a in arrays.items()}
    for k, a in arr.items():
        _check_series(k, a, n)
    cyl = boundary_energy(t, arr["force [N]"] * arr["v [m/s]"])
    ele = boundary_energy(t, arr["u_dc [V]"] * arr["i_dc [A]"])
    acc = boundary_energy(t, arr["p_acc [Pa]"] * arr["q_acc [m^3/s]"])
    total = cyl.net + ele.net + acc.net
    return CycleEnergies(cyl_in=cyl.inp, cyl_out=cyl.out, elec_in=ele.inp, elec_out=ele.out,
                         acc_in=acc.inp, acc_out=acc.out, loss=total - stored_change)


def quasi_stationary_efficiency(nets: Mapping[str, float]) -> float:
    """Eq. 4.2 over a window: boundaries with a positive net are inputs, negative outputs.

    ``nets`` maps boundary name to net energy [J]. Returns E_out/E_in [-] (nan if no input).

    >>> quasi_stationary_efficiency({"mech": -700.0, "elec": 1000.0, "acc": -50.0})
    0.75
    """
    e_in = sum(v for v in nets.values() if v > 0)
    e_out = -sum(v for v in nets.values() if v < 0)
    return e_out / e_in if e_in > 0 else math.nan


# Plant loss slots grouped as the report shows them (names of layout.POWER_NAMES).
LOSS_GROUPS: dict[str, tuple[str, ...]] = {
    "inverter + motor": ("motor_loss",),
    "pump (friction, leakage)": ("pump_friction", "pump_leakage"),
    "LH valves incl. throttling": ("lh_pist", "lh_rod"),
    "Diff valves": ("diff_pist", "diff_rod"),
    "check valves": ("cv_pist", "cv_rod", "cv_acc_a", "cv_acc_b"),
    "relief valves": ("relief",),
    "cylinder (friction, leakage, end stops)": ("cyl_friction", "cyl_leakage", "end_stop"),
    "rig (load-cylinder friction, servovalve)": ("rig_friction", "servovalve"),
}
#: the groups of LOSS_GROUPS outside the EHA: the load rig's, fed by its hydraulic supply
RIG_LOSS_GROUPS = ("rig (load-cylinder friction, servovalve)",)


def eha_loss(energies: Mapping[str, float]) -> float:
    """The EHA's own losses [J]: every group of :data:`LOSS_GROUPS` but the load rig's."""
    return float(sum(sum(energies[n] for n in names) for k, names in LOSS_GROUPS.items()
                     if k not in RIG_LOSS_GROUPS))


def rig_loss(energies: Mapping[str, float]) -> float:
    """The load rig's losses [J] (:data:`RIG_LOSS_GROUPS`), outside the EHA."""
    return float(sum(energies[n] for k in RIG_LOSS_GROUPS for n in LOSS_GROUPS[k]))


@dataclass(frozen=True)
class LossBreakdown:
    """Losses per component group [J] and the closure of the energy balances.

    Two balances: the whole plant (electric + rig supply = all losses + stored change) and
    the EHA alone (electric + load work on the rod - energy into the accumulator = EHA
    losses + change of the energy stored inside the EHA).
    """

    groups: dict[str, float]  # [J] per LOSS_GROUPS key
    inputs: float  # electric + rig supply [J]
    stored_change: float  # whole plant [J]
    residual: float  # inputs - losses - stored_change [J]
    throughput: float  # scale of the plant balance [J]
    eha_residual: float  # [J]
    eha_throughput: float  # [J]

    @property
    def eha_loss(self) -> float:
        """All groups except the rig's (:data:`RIG_LOSS_GROUPS`) [J]."""
        return sum(v for k, v in self.groups.items() if k not in RIG_LOSS_GROUPS)

    @property
    def closure(self) -> float:
        """|residual| / throughput of the whole plant [-]."""
        return abs(self.residual) / self.throughput if self.throughput > 0 else 0.0

    @property
    def eha_closure(self) -> float:
        """|EHA residual| / EHA throughput [-]."""
        return abs(self.eha_residual) / self.eha_throughput if self.eha_throughput > 0 else 0.0


def loss_breakdown(energies: Mapping[str, float], *, stored_change: float,
                   eha_stored_change: float) -> LossBreakdown:
    """Group a plant's integrated energies (``Plant.energies()``) into component losses.

    ``stored_change`` is the plant's stored energy at the end minus at the start [J]
    (``Plant.stored_energy()``), ``eha_stored_change`` the same inside the EHA's
    boundaries (:func:`eha_stored_energy`, accumulator gas excluded).
    """
    need = {n for g in LOSS_GROUPS.values() for n in g} | {"electric", "supply", "load",
                                                            "accumulator"}
    missing = sorted(need - set(energies))
    if missing:
        raise KeyError(f"energies: expected the plant's energy names, but {missing} are missing")
    groups = {k: float(sum(energies[n] for n in names)) for k, names in LOSS_GROUPS.items()}
    inputs = float(energies["electric"] + energies["supply"])
    losses = sum(groups.values())
    through = sum(abs(v) for v in groups.values()) + abs(energies["electric"]) + abs(
        energies["supply"])
    eha = sum(v for k, v in groups.items() if k not in RIG_LOSS_GROUPS)
    eha_res = (energies["electric"] + energies["load"] - energies["accumulator"] - eha
               - eha_stored_change)
    eha_through = abs(energies["electric"]) + abs(energies["load"]) + abs(
        energies["accumulator"]) + eha
    return LossBreakdown(groups, inputs, float(stored_change),
                         inputs - losses - float(stored_change), float(through),
                         float(eha_res), float(eha_through))


def eha_stored_energy(y: np.ndarray, packed: np.ndarray) -> float:
    """Energy stored inside the EHA's three boundaries [J] for plant state ``y``.

    Kinetic energy of the piston and rod (the crossbeam is beyond the load cell), of the
    rotor, compression of the oil in both chambers and both pump ports, end-stop contact.
    The accumulator is a boundary, so its gas is not counted. ``packed`` is ``Plant.params``.
    """
    from hil.plant import L
    from hil.plant.laws import liquid_energy
    from hil.plant.pack import K_B, K_J, K_KSTOP, K_MPIST, K_PREF, K_STROKE, K_VPORT
    from hil.plant.state import chamber_volumes, pressures

    alg = np.empty(L.NALG)
    pressures(y, packed, alg)
    vp, vr, _, _ = chamber_volumes(y[L.X], packed)
    b, pref = packed[K_B], packed[K_PREF]
    e = 0.5 * packed[K_MPIST] * y[L.V] ** 2 + 0.5 * packed[K_J] * y[L.OMEGA] ** 2
    e += liquid_energy(y[L.OIL_PIST], vp, alg[L.A_P_PIST], b, pref)
    e += liquid_energy(y[L.OIL_ROD], vr, alg[L.A_P_ROD], b, pref)
    e += liquid_energy(y[L.OIL_A], packed[K_VPORT], alg[L.A_P_A], b, pref)
    e += liquid_energy(y[L.OIL_B], packed[K_VPORT], alg[L.A_P_B], b, pref)
    over = max(y[L.X] - packed[K_STROKE], 0.0, -y[L.X])
    return float(e + 0.5 * packed[K_KSTOP] * over**2)


def run_energies(t: np.ndarray, v: np.ndarray, alg: np.ndarray, meas: np.ndarray,
                 rig: RigParams, *, accumulator_flow: str, stored_change: float,
                 start: int = 0, stop: int | None = None) -> CycleEnergies:
    """Boundary energies of a run given as the plant's per-period arrays (rows start:stop).

    ``t`` [s], ``v`` true rod velocity [m/s], ``alg`` (n, NALG) true algebraic outputs,
    ``meas`` (n, NM) sensor outputs. The force is the true load-cell force, the electric
    power the inverter's DC voltage times current. ``accumulator_flow`` selects the flow out
    of the accumulator: ``"estimate"`` = (A_pist - A_ann)*v (paper 002, Eq. 4.5) or
    ``"true"`` = the simulated net flow. ``stored_change`` [J] (see
    :func:`eha_stored_energy`) is subtracted from the boundary sum to give the loss; pass
    0.0 for a closed cycle that starts and ends at rest.
    """
    from hil.plant import L

    if accumulator_flow not in ("estimate", "true"):
        raise ValueError(f"accumulator_flow: expected 'estimate' or 'true', but got "
                         f"{accumulator_flow!r}")
    sl = slice(start, stop)
    vv = np.asarray(v)[sl]
    q = accumulator_flow_estimate(rig, vv) if accumulator_flow == "estimate" else \
        -alg[sl, L.A_Q_ACC]
    return cycle_energies(np.asarray(t)[sl], alg[sl, L.A_F_LC], vv, meas[sl, L.M_U_DC],
                          meas[sl, L.M_I_DC], alg[sl, L.A_P_LP], q,
                          stored_change=stored_change)


def trace_energies(trace: Any, rig: RigParams, *, accumulator_flow: str,
                   stored_change: float, start: int = 0,
                   stop: int | None = None) -> CycleEnergies:
    """:func:`run_energies` of a plant ``Trace``."""
    from hil.plant import L

    return run_energies(trace.t, trace.y[:, L.V], trace.alg, trace.meas, rig,
                        accumulator_flow=accumulator_flow, stored_change=stored_change,
                        start=start, stop=stop)
