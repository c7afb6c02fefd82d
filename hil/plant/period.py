"""The control period: one period under a held command, and a whole command profile.

A period of ``period`` [s] is split into ``NSLOT`` device slots: the drive firmware
(speed loop, valve driver) and the rig's force controller update once a slot, as digital
controllers at NSLOT/period Hz (:mod:`hil.plant.devices`); within a slot the implicit
states take ``NSUB`` SDIRK2 substeps (:mod:`hil.plant.integrator`), with the valve
openings interpolated linearly. The sensors are sampled at the end of the period
(:mod:`hil.plant.sensors`). Everything here is pure numeric code on flat arrays (slot
layout :mod:`firmware_model.slots`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from firmware_model import slots as L
from hil.plant.devices import NAUX_ALL, ND, begin_period, devices, end_period
from hil.plant.inputs import NU, openings_between
from hil.plant.integrator import (
    NSCRATCH,
    NWORK,
    keep_newton,
    newton_rows,
    start_newton,
    substep,
)
from hil.plant.pack import K_JREUSE, K_NSLOT, K_NSUB, NP
from hil.plant.sensors import measure
from hil.plant.state import pressures


@njit(cache=True)
def advance(
    y: np.ndarray,
    aux: np.ndarray,
    energy: np.ndarray,
    cmd: np.ndarray,
    p: np.ndarray,
    period: float,
    rng: np.ndarray,
    meas: np.ndarray,
    alg: np.ndarray,
    work: np.ndarray,
) -> int:
    """Advance the plant one control period under zero-order-hold ``cmd``.

    The period is split into ``NSLOT`` device slots: the drive firmware (speed
    loop, valve driver) and the rig's force controller update once a slot,
    as digital controllers at NSLOT/period Hz; within a slot the implicit
    states take ``substeps`` SDIRK2 steps. ``work`` is a (NWORK, NY) scratch
    array that keeps the Newton matrix between calls.
    Returns the Newton iterations used, or -1 if the integrator failed (Newton stalled,
    or a state is not finite).
    """
    nslot = int(p[K_NSLOT])
    nint = int(p[K_NSUB])
    hs = period / nslot
    h = hs / nint
    budget = p[K_JREUSE] * nslot * nint  # Newton iterations a kept matrix may need
    piv = np.empty(L.NY, np.int64)
    dev = np.empty(ND)
    begin_period(aux, cmd, y, p, period, dev)
    ub = np.empty(NU)
    ubs = np.empty(NU)
    jac, m, f0, flags = newton_rows(work)
    scr = np.empty((NSCRATCH, L.NPOW))
    iters = 0
    pressures(y, p, alg)
    for k in range(nslot):
        devices(aux, y, dev, p, hs, alg, ub)
        ubs[:] = ub
        for j in range(nint):
            openings_between(ub, j / nint, (j + 1) / nint, ubs)
            fresh = False
            if k == 0 and j == 0:
                started = start_newton(y, h, ubs, p, work, piv, alg, budget)
                if started < 0:
                    return -1
                fresh = started == 1
            it = substep(y, h, ubs, p, f0, jac, m, piv, energy, alg, fresh, scr, flags)
            if it < 0:
                return -1
            iters += it
        aux[L.TIME] += hs
        aux[L.F_LC] = alg[L.A_F_LC]
    end_period(aux, dev)
    keep_newton(work, piv, h, iters)
    for i in range(L.NY):
        if not math.isfinite(y[i]):
            return -1
    pressures(y, p, alg)
    measure(y, aux, alg, p, rng, meas, period)
    return iters


# A plant's arrays in one float buffer (state, auxiliary state, energies, sensors, algebraic
# outputs, packed parameters, Newton workspace; :class:`hil.plant.Plant` keeps views of
# it): a call a period then passes four arguments instead of ten, and the compiled
# function's dispatcher checks the type of each argument it is given.
B_Y = 0
B_AUX = B_Y + L.NY
B_ENERGY = B_AUX + NAUX_ALL
B_MEAS = B_ENERGY + L.NPOW
B_ALG = B_MEAS + L.NM
B_P = B_ALG + L.NALG
B_WORK = B_P + NP
NBUF = B_WORK + NWORK * L.NY


@njit(cache=True)
def advance_buffer(buf: np.ndarray, cmd: np.ndarray, period: float, rng: np.ndarray) -> int:
    """:func:`advance` on the arrays laid out in ``buf`` (``B_*``, :data:`NBUF` long)."""
    return advance(buf[B_Y:B_AUX], buf[B_AUX:B_ENERGY], buf[B_ENERGY:B_MEAS], cmd,
                   buf[B_P:B_WORK], period, rng, buf[B_MEAS:B_ALG], buf[B_ALG:B_P],
                   buf[B_WORK:NBUF].reshape((NWORK, L.NY)))


@njit(cache=True)
def run_profile(
    y: np.ndarray,
    aux: np.ndarray,
    energy: np.ndarray,
    cmds: np.ndarray,
    p: np.ndarray,
    period: float,
    rng: np.ndarray,
    meas_out: np.ndarray,
    alg_out: np.ndarray,
    y_out: np.ndarray,
    aux_out: np.ndarray,
    work: np.ndarray,
) -> int:
    """Run a whole open-loop command profile (rows of ``cmds``), recording every period.

    Returns the number of periods done; fewer than ``len(cmds)`` means failure there.
    """
    meas = np.empty(L.NM)
    alg = np.empty(L.NALG)
    for k in range(cmds.shape[0]):
        it = advance(y, aux, energy, cmds[k], p, period, rng, meas, alg, work)
        if it < 0:
            return k
        meas_out[k] = meas
        alg_out[k] = alg
        y_out[k] = y
        aux_out[k] = aux[: aux_out.shape[1]]
    return cmds.shape[0]
