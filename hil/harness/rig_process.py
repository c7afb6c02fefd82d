"""The simulated rig on a bus: plant + drive, sensor and rig firmware models as one process.

Two clocks:

- **lockstep**: every ``HOST_Sync`` frame advances the plant one control period
  with the commands received since the previous SYNC, then the rig publishes the
  period's status and sensor frames. Deterministic, as fast as the bus allows.
- **real time**: the plant advances every ``period`` seconds against an absolute
  deadline (``due += period``); overruns are counted, not absorbed by drifting. The
  sensor nodes and drives answer SYNC like real ones: on every ``HOST_Sync`` of the
  controller they send one sensor set, sampled from the plant's latest period (encoded
  when that period ends, so the SYNC only sends it; with a second plant period before
  the SYNC, the first one's). Without a SYNC for :data:`SYNC_FALLBACK` periods (a
  controller that steps on its own clock, or none) they send after every plant period.

Run it with ``python -m hil rig --interface socketcan --channel vcan0 [--lockstep]``
(``--live``: the rig's true signals to Foxglove, :mod:`hil.harness.rig_live`).

With a drive bus (``--drive-channel vcan1``) the swapped devices (a CiA 402 inverter, a
mapped valve driver) talk on that bus and the sensors and the rig node on the first one
(``--valve-channel vcan2``: the valve driver on a bus of its own); all are read in
kernel order (:class:`eha_ctrl.drives.buses.MergedReader`). In lockstep
the devices take ``HOST_Sync`` from the machine bus as their period's SYNC (the rig is one
process); in real time the CiA 402 drive acts on the DLC-0 SYNC the controller produces
on the drive bus.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from eha_ctrl.errors import EhaError
from firmware_model.nodes import SYNC, RigNodes
from hil.harness.processes import RIG_READY
from hil.harness.rig_live import RigLive, add_rig_live_arguments
from hil.plant import InitialConditions, Plant
from hil.plant.params import load_rig

log = logging.getLogger("hil.rig")


#: real time: periods without a SYNC after which the nodes send after every plant period
SYNC_FALLBACK = 3


@dataclass
class RigStats:
    periods: int = 0
    syncs: int = 0  #: real time: sensor sets sent on a SYNC
    overruns: int = 0
    max_lateness_s: float = 0.0
    drops: dict[str, int] = field(default_factory=dict)


class RigProcess:
    """Plant and firmware models bridged to a python-can bus."""

    def __init__(self, bus: can.BusABC, plant: Plant, nodes: RigNodes | None = None, *,
                 drive_bus: can.BusABC | None = None,
                 valve_bus: can.BusABC | None = None) -> None:
        """``nodes``: the rig's bus nodes (default: the project's own protocol; see
        :func:`make_nodes` for a CiA 402 inverter or a DBC-mapped valve driver);
        ``drive_bus``: the swapped devices' bus, ``valve_bus`` the valve driver's if apart
        (see module doc)."""
        self.bus = bus
        self.drive_bus = drive_bus if drive_bus is not None else bus
        self.valve_bus = valve_bus if valve_bus is not None else self.drive_bus
        self.reader: Any = bus
        buses = [bus] + [b for b in (drive_bus, valve_bus) if b is not None]
        if len(buses) > 1:
            from eha_ctrl.drives.buses import MergedReader

            self.reader = MergedReader(buses)
        self.plant = plant
        self.nodes = nodes if nodes is not None else RigNodes(bus, force0=plant.initial.force0)
        self.stats = RigStats()
        self.stop_event = threading.Event()
        #: after each period: (period, time [s], state, algebraic values, command), e.g. the
        #: live view (hil.harness.rig_live); reads only
        self.observer: Any = None
        self._meas: Any = None  # real time: the plant's latest measurement
        #: real time: the set built from a plant period, not sent yet (sent on the next SYNC)
        self._held: list[can.Message] | None = None
        self._t_sync = -math.inf  # real time: when the last SYNC came [s, monotonic]
        #: real time: poll the buses instead of sleeping in them (as the daemon's busy_poll)
        self.busy_poll = False

    def _publish(self, meas: Any) -> None:
        """The nodes' frames of one period from the measurement ``meas``, each on its bus."""
        self._send(self.nodes.frames(meas, self.plant.time))

    def _send(self, frames: list[can.Message]) -> None:
        for frame in frames:
            dev = self.nodes.device_of(frame)
            (self.bus if dev is None else self.valve_bus if dev == "VALVE"
             else self.drive_bus).send(frame)

    def _plant_step(self) -> Any:
        """Advance the plant one period on the nodes' command; the measurements."""
        cmd = self.nodes.command()
        meas = self.plant.step(cmd)
        if self.observer is not None:
            self.observer(self.stats.periods, self.plant.time, self.plant.y, self.plant.alg, cmd)
        return meas

    def _step_and_publish(self) -> None:
        self._publish(self._plant_step())
        self.stats.periods += 1

    def on_message_realtime(self, msg: can.Message, now: float) -> bool:
        """Real-time handler of one frame (``now`` [s, monotonic]); True if it was a SYNC
        and the nodes sent the period's frames, sampled from the latest plant period.

        The set is encoded when its plant period ends (:meth:`_step_realtime`), so a SYNC
        only sends it; without a plant period since the last SYNC it is built now.
        """
        if self.nodes.on_frame(msg) != SYNC or self._meas is None:
            return False
        self._t_sync = now
        held, self._held = self._held, None
        self._send(held if held is not None else self.nodes.frames(self._meas, self.plant.time))
        self.stats.syncs += 1
        return True

    def _step_realtime(self, now: float) -> None:
        """One plant period at ``now`` [s, monotonic]: its frames are built if the last set
        went out (one set per SYNC, every alive counter +1) and sent at once when no SYNC
        has come lately."""
        self._meas = self._plant_step()
        self.stats.periods += 1
        if self._held is None:
            self._held = self.nodes.frames(self._meas, self.plant.time)
        if now - self._t_sync > SYNC_FALLBACK * self.plant.period:
            held, self._held = self._held, None
            self._send(held)

    def on_message(self, msg: can.Message) -> bool:
        """Lockstep handler of one frame; True if it was a SYNC and the plant advanced."""
        if self.nodes.on_frame(msg) == SYNC:
            self._step_and_publish()
            return True
        return False

    def run_lockstep(
        self, *, max_periods: int | None = None, idle_timeout: float = 30.0
    ) -> RigStats:
        """Advance on every SYNC until stopped, ``max_periods`` or ``idle_timeout`` [s] idle
        (counted once the first frame has arrived)."""
        last = time.monotonic()
        started = False
        while not self.stop_event.is_set():
            msg = self.reader.recv(timeout=0.1)
            if msg is None:
                if started and time.monotonic() - last > idle_timeout:
                    log.info("no frame for %.1f s: stopping", idle_timeout)
                    break
                continue
            started = True
            last = time.monotonic()
            if self.on_message(msg):
                if max_periods is not None and self.stats.periods >= max_periods:
                    break
        self.stats.drops = dict(self.nodes.drops)
        return self.stats

    def run_realtime(self, *, duration: float | None = None) -> RigStats:
        """Advance every ``plant.period`` [s] against absolute deadlines until stopped.

        Garbage collection as in the daemon's loop (:mod:`eha_ctrl.period_sync`): what
        exists at the start is frozen out of the collector's reach, and the collector runs
        only right after a plant period, never while a SYNC waits for its answer."""
        import gc

        gc.collect()
        gc.freeze()
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            return self._run_realtime(duration)
        finally:
            if was_enabled:
                gc.enable()
            gc.unfreeze()

    def _run_realtime(self, duration: float | None) -> RigStats:
        from eha_ctrl.period_sync import collect_after_step

        period = self.plant.period
        t0 = time.monotonic()
        due = t0 + period
        while not self.stop_event.is_set():
            now = time.monotonic()
            while now < due:
                msg = self.reader.recv(timeout=0.0 if self.busy_poll else due - now)
                now = time.monotonic()
                if msg is not None:
                    self.on_message_realtime(msg, now)
            # late or not: take every frame already waiting before the step
            while (msg := self.reader.recv(timeout=0.0)) is not None:
                self.on_message_realtime(msg, time.monotonic())
            late = now - due
            if late > period:
                self.stats.overruns += 1
            self.stats.max_lateness_s = max(self.stats.max_lateness_s, late)
            self._step_realtime(now)
            collect_after_step()
            due += period
            if duration is not None and due - t0 > duration:
                break
        self.stats.drops = dict(self.nodes.drops)
        return self.stats


def make_nodes(bus: object, plant: Plant, *, inverter: str = "own", inverter_node_id: int = 5,
               valves: str = "own", lockstep: bool = True,
               drive_bus: object | None = None) -> RigNodes:
    """The rig's nodes: ``inverter`` "own" or "cia402" (at ``inverter_node_id``), ``valves``
    "own" or "mapped:PATH" (a valve mapping TOML, e.g. can_db/vendor/valve_j1939.toml);
    the CiA 402 drive answers on ``drive_bus`` if given."""
    if inverter == "own" and valves == "own":
        return RigNodes(bus, force0=plant.initial.force0)
    from firmware_model.cia402 import Cia402Drive, DriveRigNodes
    from firmware_model.mapped_valve import MappedValveDriver

    inv = None
    if inverter == "cia402":
        inv = Cia402Drive(bus if drive_bus is None else drive_bus, inverter_node_id,
                          period=plant.period)
        inv.tx_on_sync = not lockstep
    elif inverter != "own":
        raise EhaError(f"--inverter: expected 'own' or 'cia402', but got {inverter!r}")
    val = None
    if valves.startswith("mapped:"):
        val = MappedValveDriver(valves.partition(":")[2], period=plant.period)
    elif valves != "own":
        raise EhaError(f"--valves: expected 'own' or 'mapped:PATH', but got {valves!r}")
    return DriveRigNodes(bus, inverter=inv, valves=val, force0=plant.initial.force0)


def _parser() -> argparse.ArgumentParser:
    from eha_ctrl.io.bus import add_bus_arguments

    ap = argparse.ArgumentParser(prog="python -m hil rig", description=__doc__.splitlines()[0])
    add_bus_arguments(ap, interface="socketcan", channel="vcan0")
    ap.add_argument("--rig", type=Path, help="rig parameter file (default: the reference rig)")
    ap.add_argument("--plant-fmu", type=Path, metavar="FMU",
                    help="a co-simulation FMU as the plant (extra 'fmu'; docs/fmu.md)")
    ap.add_argument("--plant-map", type=Path, metavar="TOML",
                    help="--plant-fmu: its variables for the plant interface (default: "
                    "hil/data/plant_fmu_map.toml, the project's own plant FMU)")
    ap.add_argument("--lockstep", action="store_true", help="advance on SYNC frames")
    ap.add_argument("--duration", type=float, help="real time: stop after this many seconds")
    ap.add_argument("--max-periods", type=int, help="lockstep: stop after this many periods")
    ap.add_argument("--x0", type=float, default=0.05, help="initial rod position [m]")
    ap.add_argument("--force0", type=float, default=0.0, help="initial rig force [N]")
    ap.add_argument("--stats", type=Path, help="write the run statistics (JSON) here at exit")
    add_rig_live_arguments(ap)
    ap.add_argument("--priority", type=int, default=50,
                    help="real time: SCHED_FIFO priority when permitted (0: none)")
    ap.add_argument("--busy-poll", action="store_true",
                    help="real time: poll the buses, never sleep (a whole CPU; SCHED_FIFO only "
                         "if the kernel's RT throttling is off; docs/bus.md)")
    ap.add_argument("--inverter", default="own", help="inverter protocol: own or cia402")
    ap.add_argument("--inverter-node-id", type=int, default=5, help="CiA 402 node ID")
    ap.add_argument("--valves", default="own",
                    help="valve-driver protocol: own or mapped:PATH (mapping TOML)")
    return ap


def _check_args(args: argparse.Namespace) -> None:
    """EhaError for option combinations that cannot work, before anything is opened."""
    if args.drive_channel and args.inverter == "own" and args.valves == "own":
        raise EhaError("--drive-channel: expected --inverter cia402 or --valves mapped:PATH "
                       "(the own protocol stays on --channel), but got neither")
    if args.valve_channel and not args.valves.startswith("mapped:"):
        raise EhaError(f"--valve-channel: expected --valves mapped:PATH, but got "
                       f"{args.valves!r}")
    if args.plant_map and not args.plant_fmu:
        raise EhaError("--plant-map: expected --plant-fmu FMU as well, but got none")
    if args.plant_fmu and args.rig:
        raise EhaError("--rig: the rig file parametrises the built-in plant; with --plant-fmu "
                       "the FMU's parameters are set in --plant-map's [parameters]")
    if args.plant_fmu and args.live:
        raise EhaError("--live: the rig's live view shows the built-in plant's states; "
                       "expected no --live with --plant-fmu")


def make_plant(initial: InitialConditions, rig: Path | None = None,
               plant_fmu: Path | None = None, plant_map: Path | None = None) -> Any:
    """The rig's plant, its compiled code loaded: the built-in one with the rig file ``rig``
    or a user's co-simulation FMU ``plant_fmu`` with the mapping ``plant_map``
    (:class:`hil.plant_fmu.external.FmuPlant`, default: the project's own plant FMU's)."""
    if plant_fmu is not None:
        from hil.plant_fmu.external import DEFAULT_MAP, FmuPlant

        return FmuPlant(plant_fmu, plant_map or DEFAULT_MAP, initial=initial,
                        start_command=RigNodes(None, force0=initial.force0).command())
    params = load_rig(rig)
    Plant(params, initial=initial).step(RigNodes(None).command())  # load compiled code now
    return Plant(params, initial=initial)


def _open(args: argparse.Namespace, plant: Any) -> tuple[RigProcess, list[can.BusABC]]:
    """The rig process on its buses (all of them returned for the shutdown)."""
    from eha_ctrl.io.bus import open_buses

    bus, dbus, vbus = open_buses(
        args.interface, args.channel, drive_interface=args.drive_interface or "",
        drive_channel=args.drive_channel or "", valve_interface=args.valve_interface or "",
        valve_channel=args.valve_channel or "")
    buses = [b for b in (bus, dbus, vbus) if b is not None]
    try:
        nodes = make_nodes(bus, plant, inverter=args.inverter,
                           inverter_node_id=args.inverter_node_id, valves=args.valves,
                           lockstep=args.lockstep, drive_bus=dbus)
    except EhaError:
        for b in buses:
            b.shutdown()
        raise
    return RigProcess(bus, plant, nodes, drive_bus=dbus, valve_bus=vbus), buses


def main(argv: list[str]) -> int:
    """``python -m hil rig``: run the simulated rig on a bus."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s",
                        stream=sys.stderr)
    _check_args(args)
    live = RigLive.from_args(args)  # --live without foxglove-sdk fails here
    plant = make_plant(InitialConditions(x0=args.x0, force0=args.force0), args.rig,
                       args.plant_fmu, args.plant_map)
    try:
        proc, buses = _open(args, plant)
    except BaseException:
        if args.plant_fmu:
            plant.close()
        raise
    if live is not None:
        live.start()
        proc.observer = live

    def _stop(signum: int, frame: object) -> None:
        proc.stop_event.set()

    # restored on return: an in-process caller (a test, a forked worker) keeps its own
    old_handlers = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    proc.busy_poll = args.busy_poll
    if not args.lockstep and args.priority > 0:
        from eha_ctrl.process import polling_priority, realtime_setup

        # a log line names what was not granted
        realtime_setup(None, polling_priority(args.priority, args.busy_poll))
    print(RIG_READY, flush=True)
    try:
        stats = (proc.run_lockstep(max_periods=args.max_periods) if args.lockstep
                 else proc.run_realtime(duration=args.duration))
    finally:
        if live is not None:
            live.stop()
        for b in buses:
            b.shutdown()
        if args.plant_fmu:
            plant.close()
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
    log.info("periods=%d overruns=%d drops=%s", stats.periods, stats.overruns, stats.drops)
    if args.stats:
        from eha_ctrl.paramfile import write_atomic

        write_atomic(args.stats, json.dumps(stats.__dict__) + "\n")
    return 0
