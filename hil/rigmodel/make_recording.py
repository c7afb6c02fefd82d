"""``python -m hil make-recording``: a recording of the simulated rig with effects switched on.

    python -m hil make-recording --case vr_F-30kN_v+100 \\
        --effect coulomb_friction:Fc=150 --effect valve_dead_time:Td=0.01 --seed 3 --out rec.blf

The truth plant is the reference rig (or ``--rig``) with the library effects written
into its parameters (the same mapping the diagnosis's rig model uses), the controller
runs it in closed loop through a case of the synthetic suite, the sensors add their
noise and quantisation, and a position-sensor effect (offset, gain, lag) acts on the
recorded position. The extension chooses the format: ``.csv`` (channels with units in
the header) or a CAN log (``.blf``, ``.asc``, ``.log``, ``.mf4``) of the DBC frames of
every period, as the bus would carry them; both hold the controller's commands (``cmd_*``)
beside the measurements. Outputs are written atomically.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from pathlib import Path

import can
import numpy as np

from eha_ctrl.errors import EhaError, ParamError
from firmware_model import slots as L
from hil.plant.params import RigParams

CAN_FORMATS = (".blf", ".asc", ".log", ".mf4")


def parse_effect(spec: str) -> tuple[str, dict[str, float]]:
    """``ID:NAME=VALUE[,NAME=VALUE]`` -> (id, {name: value}); errors name the token."""
    eid, sep, rest = spec.partition(":")
    if not sep or not eid or not rest:
        raise ParamError(f"--effect {spec!r}: expected ID:NAME=VALUE[,NAME=VALUE]")
    vals: dict[str, float] = {}
    for item in rest.split(","):
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise ParamError(f"--effect {spec!r}: expected NAME=VALUE, but got {item!r}")
        try:
            vals[name.strip()] = float(value)
        except ValueError:
            raise ParamError(f"--effect {spec!r}: expected a number for {name!r}, "
                             f"but got {value!r}") from None
    return eid.strip(), vals


def truth_rig(
    effects: Mapping[str, Mapping[str, float]], rig_path: Path | None = None
) -> tuple[RigParams, tuple[float, float, float]]:
    """(rig parameters with the effects, position-sensor (offset, gain, lag))."""
    from diagnosis.effects import REGISTRY
    from diagnosis.model import supports
    from hil.rigmodel.model import load_rig_model

    # the commanded replay has every rig slot, the drives' own effects included
    model = load_rig_model(rig_path, drives="commanded")
    for eid in effects:
        eff = REGISTRY.get(eid)
        if not supports(model, eff):
            raise ParamError(f"--effect {eid}: the rig model has no slot for it (it uses "
                             f"{sorted(eff.slots)})")
    truth = model.with_effects({k: dict(v) for k, v in effects.items()})
    return truth.rig, truth.sensor


def can_frames(meas: np.ndarray, cmds: np.ndarray, dt: float) -> list[can.Message]:
    """The DBC frames of every period: drive commands, then drive/sensor status frames."""
    from eha_ctrl.io.tx import Transmitter
    from eha_ctrl.loop import inverter_command_signals, valve_command_signals
    from eha_ctrl.types import Command
    from firmware_model.nodes import RigNodes

    out: list[can.Message] = []

    class _Sink:
        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            out.append(msg)

    nodes = RigNodes(_Sink())
    ctl = Transmitter(_Sink())
    for k in range(meas.shape[0]):
        t = (k + 1) * dt
        first = len(out)
        c = cmds[k]
        cmd = Command(speed=float(c[L.C_SPEED]), enable=bool(c[L.C_ENABLE] > 0.5),
                      torque_limit=float(c[L.C_TORQUE_LIMIT]), i_lh_pist=float(c[L.C_I_LHP]),
                      i_lh_rod=float(c[L.C_I_LHR]), diff_pist=bool(c[L.C_DIFF_PIST] > 0.5),
                      diff_rod=bool(c[L.C_DIFF_ROD] > 0.5))
        ctl.send("CTRL_InverterCmd", inverter_command_signals(ctl.codec, cmd))
        ctl.send("CTRL_ValveCmd", valve_command_signals(ctl.codec, cmd))
        for f in nodes.frames(meas[k], t):
            out.append(f)
        for m in out[first:]:
            m.timestamp = t
    return out


def write_recording(path: Path, t: np.ndarray, meas: np.ndarray, cmds: np.ndarray,
                    source: str) -> None:
    """Write atomically: ``.csv`` channels with units, or a CAN log of the DBC frames."""
    ext = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        if ext == ".csv":
            from hil.rigmodel.model import COMMAND_UNITS, COMMANDS
            from recordings import Recording
            from recordings.csvfile import to_csv_text
            from recordings.drives import CHANNELS

            ch = {n: meas[:, i] for i, n in enumerate(L.MEAS_NAMES)}
            units = {n: CHANNELS[n][1] if n in CHANNELS else "-" for n in L.MEAS_NAMES}
            # the controller's commands too, as a CAN log carries them (cmd_*)
            ch.update({n: cmds[:, col] for n, col in COMMANDS.items()})
            units.update(COMMAND_UNITS)
            ch["t"] = t - t[0]
            units["t"] = "s"
            rec = Recording.from_arrays(ch, units, source=source)
            tmp.write_text(to_csv_text(rec), encoding="utf-8")
        elif ext in CAN_FORMATS:
            from recordings.recorder import Recorder

            frames = can_frames(meas, cmds, float(t[1] - t[0]) if len(t) > 1 else 1e-3)
            with Recorder(tmp) as rec_:
                for f in frames:
                    rec_.on_message_received(f)
        else:
            raise ParamError(f"--out {path}: expected .csv or one of {CAN_FORMATS}, "
                             f"but got {ext!r}")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def make_recording(case_name: str, effects: Mapping[str, Mapping[str, float]], seed: int,
                   out: Path, rig_path: Path | None = None) -> dict[str, object]:
    """Run the case on the truth rig and write the recording; returns a short summary."""
    from hil.harness.closed_loop import run
    from hil.rigmodel.model import sensed_position
    from hil.suite.cases import load_suite

    rig, sensor = truth_rig(effects, rig_path)
    try:
        case = load_suite().case(case_name)
    except (KeyError, ParamError) as exc:
        raise ParamError(f"--case {case_name!r}: {exc}") from None
    res = run(case.velocity, case.force, case.duration, x0=case.spec.x0, rig=rig, seed=seed)
    if res.error:
        raise EhaError(f"case {case_name}: the simulation failed: {res.error}")
    meas = res.meas.copy()
    dt = float(res.t[1] - res.t[0])
    meas[:, L.M_X] = sensed_position(meas[:, L.M_X], sensor, dt,
                                     rig.sensors.position_resolution)
    desc = "; ".join(f"{k}:{','.join(f'{n}={v}' for n, v in p.items())}"
                     for k, p in effects.items()) or "no effect"
    write_recording(out, res.t, meas, res.cmd, f"{case_name} [{desc}] seed {seed}")
    return {"case": case_name, "periods": int(len(res.t)), "effects": desc, "out": str(out)}


def make_recording_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m hil make-recording",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--case", required=True, help="a case of the synthetic suite")
    ap.add_argument("--effect", action="append", default=[], metavar="ID:NAME=VALUE[,...]",
                    help="switch on a library effect in the truth plant (repeatable)")
    ap.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    ap.add_argument("--out", type=Path, required=True, help=".csv, .blf, .asc, .log or .mf4")
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    args = ap.parse_args(argv)
    effects: dict[str, dict[str, float]] = {}
    for spec in args.effect:
        eid, vals = parse_effect(spec)
        if eid in effects:
            raise ParamError(f"--effect {eid}: given twice")
        effects[eid] = vals
    if args.out.suffix.lower() not in (".csv", *CAN_FORMATS):
        raise ParamError(f"--out {args.out}: expected .csv or one of {CAN_FORMATS}, "
                         f"but got {args.out.suffix!r}")
    summary = make_recording(args.case, effects, args.seed, args.out, args.rig)
    print(f"wrote {summary['out']}: {summary['case']}, {summary['periods']} periods, "
          f"{summary['effects']}")
    return 0
