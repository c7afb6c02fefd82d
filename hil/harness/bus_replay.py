"""Replay suite cases over a bus: rig and controller daemon as separate processes.

For each case the rig (``python -m hil rig --lockstep``) and the controller daemon
(``eha-ctrl run --lockstep``) start on the bus; this process is the host: it runs
the case's request and force profiles with :class:`~hil.harness.bus_runner.BusRunner`,
records every frame (``DIR/recordings/CASE.blf``), then decodes the recording
through the DBC into the same result the in-process replay produces, so the same
metrics and report follow. Quantities the bus does not carry are taken as a
measuring system would: velocity from the filtered derivative of the measured
position, pressures as measured, energies from the bus signals (DC power, load-cell
force times velocity).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from eha_ctrl.errors import EhaError
from firmware_model import slots as L
from hil.harness.bus_runner import BusRunner, HostProfile
from hil.harness.closed_loop import STATUS_NAMES, Result
from hil.harness.processes import rig_and_daemon
from hil.plant.params import RigParams, load_rig
from recordings.drives import decode_frames
from recordings.recorder import Recorder, read_log

#: Savitzky-Golay window for the velocity from position [periods] (+-10 ms)
VELOCITY_WINDOW = 21


def parse_bus(spec: str) -> tuple[str, str]:
    """``interface:channel`` (e.g. ``socketcan:vcan0``)."""
    iface, sep, channel = spec.partition(":")
    if not sep or not iface or not channel:
        raise EhaError(f"--bus {spec!r}: expected INTERFACE:CHANNEL, e.g. socketcan:vcan0")
    return iface, channel


def run_case_over_bus(case: Any, interface: str, channel: str, workdir: Path,
                      period: float = 1e-3, plant_args: Sequence[str] = (),
                      rig: RigParams | None = None) -> Result:
    """Run one case in lockstep over ``interface:channel``; the recording stays in workdir.
    ``plant_args``: the rig's plant options (``PlantSetup.rig_args``), ``rig`` its
    parameters (the cylinder's areas for the result; default: the reference rig)."""
    import can

    from eha_ctrl.io.bus import open_bus

    n = int(round(case.duration / period))
    tk = period * np.arange(n)
    prof = HostProfile(v=np.array([case.velocity(t) for t in tk]), x=np.full(n, math.nan),
                       force=np.array([case.force(t) for t in tk]))
    rig_args = ["-m", "hil", "rig", "--interface", interface, "--channel", channel,
                "--lockstep", "--x0", str(case.spec.x0), "--force0", str(case.force(0.0)),
                "--max-periods", str(n), *plant_args]
    ctl_args = ["-m", "eha_ctrl.cli", "run", "--interface", interface, "--channel", channel,
                "--lockstep", "--max-steps", str(n)]
    rec_path = workdir / "recordings" / f"{case.name}.blf"
    with rig_and_daemon(rig_args, ctl_args):
        bus: can.BusABC = open_bus(interface, channel, fd=True)
        rec = Recorder(rec_path)
        try:
            BusRunner(bus, listeners=[rec], answer_timeout=60.0).run(prof)
        finally:
            rec.stop()
            bus.shutdown()
    return result_from_recording(rec_path, prof, period, rig)


def result_from_recording(path: Path, prof: HostProfile, period: float,
                          rig: RigParams | None = None) -> Result:
    """The in-process replay's :class:`Result`, rebuilt from a bus recording of ``rig``
    (default: the reference rig; its cylinder areas give the accumulator's flow)."""
    cyl = (rig if rig is not None else load_rig()).cylinder
    ch = decode_frames(read_log(path), source=str(path))
    n = min(len(ch["t"]), len(prof))
    t = period * np.arange(1, n + 1)
    x = ch["x"][:n]
    w = min(VELOCITY_WINDOW, n - (1 - n % 2)) if n > 5 else 0
    v = savgol_filter(x, w, 2, deriv=1, delta=period) if w >= 5 else np.gradient(x, period)
    alg = np.zeros((n, L.NALG))
    for name, idx in (("p_pist", L.A_P_PIST), ("p_rod", L.A_P_ROD), ("p_A", L.A_P_A),
                      ("p_B", L.A_P_B), ("p_acc", L.A_P_LP)):
        alg[:, idx] = ch[name][:n]
    alg[:, L.A_F_LC] = ch["f_lc"][:n]
    meas = np.zeros((n, L.NM))
    for i, name in enumerate(L.MEAS_NAMES):
        if name in ch:
            meas[:, i] = ch[name][:n]
    cmd = np.zeros((n, L.NC))
    for col, name in ((L.C_SPEED, "cmd_speed"), (L.C_ENABLE, "cmd_enable"),
                      (L.C_I_LHP, "cmd_i_lh_pist"), (L.C_I_LHR, "cmd_i_lh_rod"),
                      (L.C_DIFF_PIST, "cmd_diff_pist"), (L.C_DIFF_ROD, "cmd_diff_rod")):
        cmd[:, col] = np.nan_to_num(ch[name][:n])
    cmd[:, L.C_FORCE] = prof.force[:n]
    status = np.zeros((n, len(STATUS_NAMES)))
    status[:, STATUS_NAMES.index("live")] = np.nan_to_num(ch["ctrl_quadrant"][:n])
    status[:, STATUS_NAMES.index("hold")] = np.nan_to_num(ch["ctrl_hold"][:n])
    status[:, STATUS_NAMES.index("phase")] = np.nan_to_num(ch["ctrl_phase"][:n])
    # the velocity the controller worked on (its limited request), where it said so
    v_cmd = ch["ctrl_v_cmd"][:n] if "ctrl_v_cmd" in ch else np.full(n, np.nan)
    status[:, STATUS_NAMES.index("v_req")] = np.where(np.isfinite(v_cmd), v_cmd, prof.v[:n])
    # boundary energies as a test bench measures them (paper 002, Eqs. 4.3-4.5); the loss is
    # their balance (booked on one slot: the bus carries no per-component breakdown)
    p_el = ch["u_dc"][:n] * ch["i_dc"][:n]
    p_load = ch["f_lc"][:n] * v
    q_acc = -(cyl.area_piston - cyl.area_annulus) * v  # differential flow into it
    p_acc = ch["p_acc"][:n] * q_acc
    energy = {name: 0.0 for name in L.POWER_NAMES}
    for name in ("supply", "rig_friction", "servovalve"):  # the load rig's: not on the bus
        energy[name] = math.nan
    energy["electric"] = float(np.sum(p_el) * period)
    energy["load"] = float(np.sum(p_load) * period)
    energy["accumulator"] = float(np.sum(p_acc) * period)
    energy[L.POWER_NAMES[L.LOSS_SLOTS[0]]] = (energy["electric"] + energy["load"]
                                             - energy["accumulator"])
    return Result(t, prof.v[:n].copy(), prof.force[:n].copy(), v, x.copy(), alg, meas, cmd,
                  status, energy)
