"""Run suite cases in-process, in parallel on a process pool, with a progress bar."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import can
import numpy as np
from tqdm import tqdm

from firmware_model import slots as L
from hil.harness.closed_loop import run
from hil.plant.params import load_rig
from hil.suite.cases import Case, load_suite
from hil.suite.metrics import evaluate

PLOT_DECIMATE = 4  # keep every 4th period for the plots
#: ``--bus direct``: lockstep with direct calls, decoded like a bus recording
DIRECT = "direct"


def run_case(case: Case, sink: Any = None, rig: Any = None,
             ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metrics, decimated traces for the plots) of one case on ``rig`` (default: the
    reference rig) with the case's variant; ``sink``: the live view's
    (:func:`hil.harness.closed_loop.run`)."""
    case_rig = case.rig(rig)
    res = run(case.velocity, case.force, case.duration, x0=case.spec.x0, sink=sink,
              rig=case_rig)
    return summarise(case, res, case_rig, base=rig)


def summarise(case: Case, res: Any, rig: Any = None, base: Any = None,
              ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(metrics, decimated plot traces) of one finished run (in-process or from a bus) on
    ``rig`` (default: the reference rig); a case's variant over ``base`` is named in the
    metrics (``rig_variant``)."""
    met = evaluate(case, res, rig)
    if case.variant:
        from hil.suite.spread import variant_label

        met["rig_variant"] = variant_label(base if base is not None else load_rig(),
                                           dict(case.variant))
    k = PLOT_DECIMATE
    cyl = (rig if rig is not None else load_rig()).cylinder
    a_p = cyl.area_piston
    p_load = res.alg[:, L.A_P_PIST] - cyl.area_annulus / a_p * res.alg[:, L.A_P_ROD]
    trace = {
        "t": res.t[::k],
        "v": res.v[::k],
        "v_case": res.v_case[::k],
        "force_pload": (-p_load * a_p)[::k],  # pulling force from p_load [N]
        "f_case": res.f_case[::k],
        "live": res.status_of("live")[::k],
    }
    return met, trace


def _job(args: tuple[str | None, str, str | None],
         ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    path, name, rig_path = args
    return run_case(load_suite(path).case(name),
                    rig=load_rig(rig_path) if rig_path is not None else None)


def run_cases(
    cases: Iterable[Case], *, workers: int = 2, path: str | None = None, progress: bool = True,
    rig_path: str | None = None,
) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Run cases (in order of the input) on ``workers`` processes (1 = in this process), on
    the rig file ``rig_path`` (default: the reference rig) with each case's variant."""
    cases = list(cases)
    if workers <= 1:
        it = tqdm(cases, desc="cases", disable=not progress)
        rig = load_rig(rig_path) if rig_path is not None else None
        return [run_case(c, rig=rig) for c in it]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        jobs = [(path, c.name, rig_path) for c in cases]
        return list(tqdm(pool.map(_job, jobs), total=len(jobs), desc="cases",
                         disable=not progress))


def host_profile(case: Case, period: float = 1e-3) -> Any:
    """The host's per-period request and force of ``case`` (velocity mode)."""
    import math

    from hil.harness.bus_runner import HostProfile

    n = int(round(case.duration / period))
    tk = period * np.arange(n)
    return HostProfile(v=np.array([case.velocity(t) for t in tk]), x=np.full(n, math.nan),
                       force=np.array([case.force(t) for t in tk]))


def run_case_direct(case: Case, workdir: Path, drives: Any = None,
                    period: float = 1e-3, sink: Any = None, plant: Any = None) -> Any:
    """``case`` in lockstep with direct calls (:func:`hil.harness.direct.run_direct`), its frames
    written as a recording and decoded like one from a bus: the result any bus run in
    lockstep gives (the frames are the same). ``sink``: the live view's (every step's
    observation); ``plant``: a :class:`hil.harness.direct.PlantSetup` (default: built-in)."""
    from eha_ctrl.cli import make_step
    from eha_ctrl.observe import StepObserver
    from hil.harness.bus_replay import result_from_recording
    from hil.harness.direct import PlantSetup, run_direct

    prof = host_profile(case, period)
    step = make_step()
    setup = plant if plant is not None else PlantSetup()
    the_plant = setup.make(case.spec.x0, case.force(0.0))
    try:
        frames = run_direct(prof, the_plant, step, period, drives=drives,
                            observer=None if sink is None else StepObserver(sink, step))
    finally:
        setup.close(the_plant)
    path = workdir / "recordings" / f"{case.name}.blf"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".blf.tmp")
    with can.BLFWriter(str(tmp)) as w:
        for m in frames:
            w.on_message_received(m)
    tmp.replace(path)
    return result_from_recording(path, prof, period, setup.rig_params())


def run_case_over_buses(case: Case, bus: str, workdir: Path, drives: Any,
                        drive_bus: str | None = None, valve_bus: str | None = None,
                        period: float = 1e-3, plant_args: Sequence[str] = (),
                        rig: Any = None) -> Any:
    """``case`` in lockstep over ``bus`` (the drives on ``drive_bus``, the valve driver on
    ``valve_bus`` if given; all INTERFACE:CHANNEL), the rig and the daemon as processes
    with the drive protocols of ``drives`` (:class:`hil.harness.direct.DriveSetup`); the
    recording (every bus) stays in workdir."""
    from eha_ctrl.io.bus import open_bus
    from eha_ctrl.io.codec import Codec
    from hil.harness.bus_replay import parse_bus, result_from_recording
    from hil.harness.bus_runner import BusRunner
    from hil.harness.direct import daemon_toml
    from hil.harness.processes import rig_and_daemon
    from recordings.recorder import Recorder

    iface, channel = parse_bus(bus)
    d_iface, d_channel = parse_bus(drive_bus) if drive_bus else ("", "")
    v_iface, v_channel = parse_bus(valve_bus) if valve_bus else ("", "")
    prof = host_profile(case, period)
    n = len(prof)
    rec_path = workdir / "recordings" / f"{case.name}.blf"
    rec_path.parent.mkdir(parents=True, exist_ok=True)
    settings = {"interface": iface, "channel": channel, "lockstep": True, "period": period,
                "startup_timeout": 600.0, **drives.daemon_settings()}
    rig_bus = ["--interface", iface, "--channel", channel]
    if drive_bus:
        settings.update(drive_interface=d_iface, drive_channel=d_channel)
        rig_bus += ["--drive-interface", d_iface, "--drive-channel", d_channel]
    if valve_bus:
        settings.update(valve_interface=v_iface, valve_channel=v_channel)
        rig_bus += ["--valve-interface", v_iface, "--valve-channel", v_channel]
    cfg = workdir / "daemon.toml"
    cfg.write_text(daemon_toml(settings))
    # the daemon first: its CiA 402 start-up waits for the drive's boot-up at power-on
    ctl_args = ["-m", "eha_ctrl.cli", "run", "--config", str(cfg), "--max-steps", str(n)]
    rig_args = ["-m", "hil", "rig", *rig_bus, "--lockstep", "--x0", str(case.spec.x0),
                "--force0", str(case.force(0.0)), "--max-periods", str(n), *drives.rig_args(),
                *plant_args]
    with rig_and_daemon(rig_args, ctl_args, daemon_first=True):
        hbus = open_bus(iface, channel, fd=True)
        dbus = open_bus(d_iface, d_channel, fd=True) if drive_bus else None
        vbus = open_bus(v_iface, v_channel, fd=True) if valve_bus else None
        rec = Recorder(rec_path)
        try:
            BusRunner(hbus, listeners=[rec], answer_timeout=60.0, drive_bus=dbus,
                      valve_bus=vbus, answer=drives.answer(Codec(), period)).run(prof)
        finally:
            rec.stop()
            for b in (hbus, dbus, vbus):
                if b is not None:
                    b.shutdown()
    return result_from_recording(rec_path, prof, period, rig)


def run_cases_over_bus(
    cases: Iterable[Case], bus: str, workdir: Any, *, progress: bool = True,
    drives: Any = None, drive_bus: str | None = None, valve_bus: str | None = None,
    plant: Any = None,
) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Run cases one after the other over ``bus`` (INTERFACE:CHANNEL, or ``direct``: direct
    calls) in lockstep, the rig and the controller daemon as separate processes; every
    case's recording stays in workdir. ``drives``: the drive protocols
    (:class:`hil.harness.direct.DriveSetup`, default the own), on ``drive_bus`` / ``valve_bus``
    if given; ``plant``: the rig's plant (:class:`hil.harness.direct.PlantSetup`, default
    the built-in one)."""
    from hil.harness.bus_replay import parse_bus, run_case_over_bus
    from hil.harness.direct import DriveSetup, PlantSetup

    drives = drives if drives is not None else DriveSetup()
    plant = plant if plant is not None else PlantSetup()
    workdir = Path(workdir)
    out = []
    for c in tqdm(list(cases), desc=f"cases over {bus}", disable=not progress):
        if bus == DIRECT:
            res = run_case_direct(c, workdir, drives, plant=plant)
        elif drives.own and not drive_bus and not valve_bus:
            iface, channel = parse_bus(bus)
            res = run_case_over_bus(c, iface, channel, workdir, plant_args=plant.rig_args(),
                                    rig=plant.rig_params())
        else:
            res = run_case_over_buses(c, bus, workdir, drives, drive_bus, valve_bus,
                                      plant_args=plant.rig_args(), rig=plant.rig_params())
        out.append(summarise(c, res, plant.rig_params()))
    return out
