"""A tight-tolerance reference solution of the same plant model.

The compiled plant integrates the implicit states with a fixed-step SDIRK2.
This module integrates exactly the same hybrid model (same right-hand side,
same device firmware updated once a device slot) with scipy's Radau IIA
(order 5, adaptive) at a tight tolerance, restarted at every device slot
where the zero-order-hold inputs jump. It is slow and exists to measure the
fixed-step scheme's accuracy (``bench/plant.py``, the plant tests).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from eha_ctrl.errors import SimulationError
from firmware_model import slots as L
from hil.plant import InitialConditions, Trace, initial_state
from hil.plant.devices import ND, begin_period, devices, end_period
from hil.plant.inputs import NU
from hil.plant.integrator import jacobian
from hil.plant.pack import K_NSLOT, SCALE0, pack
from hil.plant.params import RigParams
from hil.plant.rhs import rhs
from hil.plant.sensors import measure, noise_state
from hil.plant.state import pressures


def reference_run(
    rig: RigParams,
    initial: InitialConditions,
    cmds: np.ndarray,
    *,
    period: float = 1e-3,
    rtol: float = 1e-9,
    atol_factor: float = 1e-2,
    mode: float = 0.0,
    method: str = "Radau",
) -> tuple[np.ndarray, np.ndarray]:
    """(y, alg) at the end of every period, integrated with ``method`` at ``rtol``.

    ``atol`` per state is ``atol_factor`` times the state's Newton scale
    (10 Pa of pressure per volume, 10 nm, 0.1 um/s, 1e-4 rad/s). ``method`` is one of
    scipy's implicit methods ("Radau", "BDF", "LSODA"), all given the same Jacobian.
    """
    tr = reference_trace(rig, initial, cmds, period=period, rtol=rtol, atol_factor=atol_factor,
                         mode=mode, method=method)
    return tr.y, tr.alg


def reference_trace(
    rig: RigParams,
    initial: InitialConditions,
    cmds: np.ndarray,
    *,
    period: float = 1e-3,
    rtol: float = 1e-9,
    atol_factor: float = 1e-2,
    mode: float = 0.0,
    method: str = "Radau",
    seed: int = 0,
) -> Trace:
    """The whole :class:`hil.plant.Trace` of :func:`reference_run`: also the auxiliary
    state and the sensors (:func:`hil.plant.sensors.measure`, their noise drawn from
    ``seed`` as the plant does) at the end of every period; no energies (zeros)."""
    p = pack(rig, mode)
    y, aux = initial_state(rig, initial)
    aux[L.REPLAY_F_PREV] = initial.force0
    nslot = int(p[K_NSLOT])
    hs = period / nslot
    atol = atol_factor * p[SCALE0 : SCALE0 + L.NY]
    n = cmds.shape[0]
    ys = np.zeros((n, L.NY))
    algs = np.zeros((n, L.NALG))
    auxs = np.zeros((n, L.NAUX))
    meas = np.zeros((n, L.NM))
    rng = noise_state(seed)
    dev = np.zeros(ND)
    ub = np.zeros(NU)
    alg = np.zeros(L.NALG)
    f = np.zeros(L.NY)
    pw = np.zeros(L.NPOW)
    jac = np.zeros((L.NY, L.NY))

    def fun(t: float, z: np.ndarray) -> np.ndarray:
        out = np.empty(L.NY)
        rhs(z, t / hs, ub, p, out, pw, alg)
        return out

    def jacf(t: float, z: np.ndarray) -> np.ndarray:
        jacobian(np.ascontiguousarray(z), t / hs, ub, p, jac)
        return jac.copy()

    for k in range(n):
        begin_period(aux, cmds[k], y, p, period, dev)
        pressures(y, p, alg)
        for _ in range(nslot):
            devices(aux, y, dev, p, hs, alg, ub)
            sol = solve_ivp(fun, (0.0, hs), y, method=method, rtol=rtol, atol=atol, jac=jacf,
                            first_step=hs / 64)
            if not sol.success:
                raise SimulationError(f"reference integrator failed in period {k}: {sol.message}")
            y = np.ascontiguousarray(sol.y[:, -1])
            rhs(y, 1.0, ub, p, f, pw, alg)
            aux[L.F_LC] = alg[L.A_F_LC]
            aux[L.TIME] += hs
        end_period(aux, dev)
        pressures(y, p, alg)
        measure(y, aux, alg, p, rng, meas[k], period)
        ys[k] = y
        algs[k] = alg
        auxs[k] = aux[: L.NAUX]
    t = period * np.arange(1, n + 1)
    return Trace(period, t, meas, algs, ys, auxs, np.zeros(L.NPOW))
