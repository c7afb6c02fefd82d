"""Compiled fixed-step closed-loop simulation of the EMPS axis."""

from __future__ import annotations

import numba
import numpy as np

#: indices into the flat parameter array of :func:`simulate_emps`
P_KP, P_KV, P_GTAU, P_UMAX, P_MASS, P_VISC, P_FCP, P_FCN, P_SPEAK, P_SVS, P_OFF, \
    P_SOFF, P_SGAIN, P_STAU, P_VREG, P_QUANT = range(16)
NP = 16


@numba.njit(cache=True, fastmath=False)
def simulate_emps(
    qg: np.ndarray, fext: np.ndarray, noise: np.ndarray, dt: float, p: np.ndarray,
    nsub: int, y0: float, v0: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop run from the reference ``qg`` [m] and external force ``fext`` [N].

    Each period dt [s]: the controller reads the measured position y_k [m] (sensor model
    plus ``noise`` [m], rounded to the resolution p[P_QUANT] [m] if > 0), estimates
    the velocity (y_k - y_{k-2})/(2 dt), outputs
    nu_k = kp*kv*(qg_k - y_k) - kv*v_est clipped to +-umax [V]; the force gtau*nu_k [N]
    is held over the period, integrated with ``nsub`` linearly implicit Euler substeps
    of M*a = F + fext - F0 - Fv*v - friction(v). Returns (y, nu, v_true).
    Starts with measured position y0 [m] and velocity v0 [m/s].
    """
    n = qg.size
    y = np.empty(n)
    u = np.empty(n)
    vt = np.empty(n)
    kp, kv, gtau, umax = p[P_KP], p[P_KV], p[P_GTAU], p[P_UMAX]
    m = max(p[P_MASS], 1e-3)
    fv, fcp, fcn = p[P_VISC], p[P_FCP], p[P_FCN]
    speak, svs, off = p[P_SPEAK], p[P_SVS], p[P_OFF]
    soff, sg, stau, vreg = p[P_SOFF], 1.0 + p[P_SGAIN], p[P_STAU], p[P_VREG]
    quant = p[P_QUANT]
    h = dt / nsub
    lag = np.exp(-h / stau) if stau > 0.0 else 0.0
    q = (y0 - soff) / sg
    v = v0 / sg
    s = q  # lagged position seen by the sensor [m]
    ym1 = y0 - v0 * dt
    ym2 = y0 - 2.0 * v0 * dt
    for k in range(n):
        yk = soff + sg * s + noise[k]
        if quant > 0.0:
            yk = quant * np.round(yk / quant)
        nu = kp * kv * (qg[k] - yk) - kv * (yk - ym2) / (2.0 * dt)
        if nu > umax:
            nu = umax
        elif nu < -umax:
            nu = -umax
        y[k] = yk
        u[k] = nu
        vt[k] = v
        f = gtau * nu + fext[k] - off
        for _ in range(nsub):
            th = np.tanh(v / vreg)
            dth = (1.0 - th * th) / vreg
            fc = fcp if v >= 0.0 else fcn
            if svs > 0.0 and speak != 0.0:
                e = np.exp(-(v / svs) ** 2)
                fc_v = fc + speak * e
                dfc = speak * e * (-2.0 * v / (svs * svs))
            else:
                fc_v = fc
                dfc = 0.0
            fr = fv * v + fc_v * th
            dfr = fv + fc_v * dth + dfc * th
            dv = h * (f - fr) / (m + h * max(dfr, 0.0))
            q += h * (v + 0.5 * dv)
            v += dv
            s = q + (s - q) * lag
        ym2 = ym1
        ym1 = yk
    return y, u, vt
