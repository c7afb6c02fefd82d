"""``eha-ctrl``: the controller daemon.

    eha-ctrl run --interface socketcan --channel can0          real time, 1 kHz
    eha-ctrl run --config /etc/eha/daemon.toml
    eha-ctrl run --interface socketcan --channel vcan0 --lockstep
    eha-ctrl check --config daemon.toml [--params controller.toml]
    eha-ctrl run --channel can0 --live [--live-port 8765] [--live-mcap run.mcap]   live view
    eha-ctrl run --channel can0 --record run.blf               black box (eha_ctrl.blackbox)
    eha-ctrl jog --channel vcan0 --velocity 0.05 --for 2       jog (eha_ctrl.jog)
    eha-ctrl reload --pid N                                    re-read the parameter file
    eha-ctrl run --channel can0 --inverter cia402 --inverter-node-id 5 \
                 --valves mapped --valve-mapping valve_driver.toml      real drives
    eha-ctrl run --channel can0 --drive-channel can1 --inverter cia402 ...  drives on can1

Drives: ``inverter = "own" | "cia402"`` and ``valves = "own" | "mapped"`` select the
backends (docs/drives.md). Before "controller ready" the daemon runs their start-up (CiA
402: NMT, SDO configuration and checks, OPERATIONAL) and exits with status 2 naming the
failed step if a drive does not come up within ``startup_timeout``. ``drive_channel``
gives the drives a classic CAN bus of their own beside the machine bus (``channel``),
``valve_channel`` the valve driver one apart from the inverter's; the daemon reads them
all in kernel order.

``--live`` streams the loop's internal signals to Foxglove (docs/live.md; the extra
``live``). SIGHUP re-reads the parameter file, taken only in HOLD or at rest
(:mod:`eha_ctrl.reload`).

SIGTERM and SIGINT take the actuator to HOLD, then the daemon exits with 0. Under
systemd (``Type=notify``) it reports READY=1 once the bus is open and WATCHDOG=1
while the loop runs. Logs are one line each, ``--log-format json`` for machines.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import can

from eha_ctrl.blackbox import FORMATS as RECORD_FORMATS
from eha_ctrl.blackbox import BlackBox
from eha_ctrl.daemon_tools import DaemonTools, add_live_arguments
from eha_ctrl.drives import (
    INVERTERS,
    VALVES,
    DriveSettings,
    backend_class,
    inverter_factory,
    start_backends,
    valve_factory,
)
from eha_ctrl.drives.cia402_config import Cia402Config
from eha_ctrl.errors import EhaError, ParamError
from eha_ctrl.io.bus import add_bus_arguments, open_buses
from eha_ctrl.io.guard import GuardParams
from eha_ctrl.loop import BusIO, ControlLoop
from eha_ctrl.paramfile import load, load_toml, param, write_atomic
from eha_ctrl.params import load_params
from eha_ctrl.process import (
    isolate_cpu,
    polling_priority,
    realtime_setup,
    restore_affinity,
    sd_notify,
)
from eha_ctrl.provenance import project_version
from eha_ctrl.stepper import ControllerStep

log = logging.getLogger("eha_ctrl")


@dataclass(frozen=True)
class DaemonConfig:
    """The daemon's own settings (``--config`` TOML; flags override)."""

    interface: str = param("-", doc="python-can interface, e.g. socketcan", default="socketcan")
    channel: str = param("-", doc="e.g. can0", default="can0")
    drive_interface: str = param("-", doc="the drive bus's interface ('' = interface)",
                                 default="")
    drive_channel: str = param("-", doc="a separate bus for the cia402 / mapped drives, e.g. "
                               "can1 ('' = the drives share channel)", default="")
    valve_interface: str = param("-", doc="the valve bus's interface ('' = drive_interface)",
                                 default="")
    valve_channel: str = param("-", doc="a bus of its own for the mapped valve driver, e.g. "
                               "can2 ('' = with the inverter)", default="")
    period: float = param("s", 1e-4, 0.1, doc="control period", default=1e-3)
    lockstep: bool = param("-", doc="step on SYNC frames instead of the clock", default=False)
    period_sync: bool = param("-", doc="real time: send HOST_Sync (the CANopen SYNC) at every "
                              "tick and step once the period's sensor and drive frames are in "
                              "(eha_ctrl.period_sync); false: step on the clock tick",
                              default=True)
    input_deadline: float = param("-", 0.05, 0.95, doc="period_sync: step at the latest at "
                                  "this fraction of the period after the SYNC", default=0.6)
    source_guard: bool = param("-", doc="use the host's request only if it was the period's "
                               "single valid frame; a second sender trips HOLD "
                               "(eha_ctrl.io.guard)", default=False)
    params: str = param("-", doc="controller parameter file ('' = shipped reference)", default="")
    busy_poll: bool = param("-", doc="real time: wait for frames and ticks by polling the bus, "
                            "never sleeping (takes a whole CPU: set cpu; for hosts whose "
                            "sleeps wake late, e.g. virtual machines; docs/bus.md). SCHED_FIFO "
                            "is then asked for only if the kernel's RT throttling is off",
                            default=False)
    cpu: int = param("-", -1, 1023, doc="pin to this CPU (-1: no pinning)", default=-1)
    isolate_cpu: bool = param("-", doc="real time: also move every other task that may be "
                              "moved off that CPU for the run, and back at exit (needs cpu; "
                              "root for others' tasks; docs/bus.md)", default=False)
    priority: int = param("-", 1, 99, doc="SCHED_FIFO priority when permitted", default=50)
    log_format: str = param("-", doc="text or json", default="text")
    inverter: str = param("-", doc="inverter protocol: own (eha.dbc) or cia402", default="own")
    inverter_node_id: int = param("-", 1, 127, doc="CiA 402 node ID", default=5)
    inverter_eds: str = param("-", doc="EDS of the CiA 402 drive ('' = simulated inverter)",
                              default="")
    inverter_mode: str = param("-", doc="CiA 402 mode: csv or pv", default="csv")
    inverter_velocity_unit: float = param("rpm", 1e-4, 100.0,
                                          doc="one increment of 0x60FF/0x606C", default=0.1)
    heartbeat_timeout: float = param("s", 0.002, 10.0, doc="CiA 402 heartbeat consumer time",
                                     default=0.05)
    inverter_dc_current_object: int = param(
        "-", 0, 0x5FFF, doc="CiA 402 manufacturer object of the DC link current [10 mA] "
        "mapped into TPDO2 (0: none; the simulated inverter: 0x2010)", default=0)
    valves: str = param("-", doc="valve-driver protocol: own (eha.dbc) or mapped", default="own")
    valve_mapping: str = param("-", doc="valves = mapped: the mapping TOML", default="")
    startup_timeout: float = param("s", 0.1, 600.0, doc="drive start-up must finish within",
                                   default=5.0)

    def validate(self) -> None:
        if self.isolate_cpu and self.cpu < 0:
            raise ParamError("key 'isolate_cpu' [-]: expected a CPU to isolate (key 'cpu' "
                             f">= 0), but got cpu = {self.cpu}")
        if self.log_format not in ("text", "json"):
            raise ParamError(
                f"key 'log_format' [-]: expected 'text' or 'json', but got {self.log_format!r}"
            )
        if self.inverter not in INVERTERS:
            raise ParamError(f"key 'inverter' [-]: expected {_names(INVERTERS)}, but got "
                             f"{self.inverter!r}")
        if self.inverter_mode not in ("csv", "pv"):
            raise ParamError(f"key 'inverter_mode' [-]: expected 'csv' or 'pv', but got "
                             f"{self.inverter_mode!r}")
        if self.valves not in VALVES:
            raise ParamError(f"key 'valves' [-]: expected {_names(VALVES)}, but got "
                             f"{self.valves!r}")
        if self.valves == "mapped" and not self.valve_mapping:
            raise ParamError("key 'valve_mapping' [-]: expected a mapping file with "
                             "valves = 'mapped', but got ''")
        if self.drive_channel:
            if self.inverter == "own" and self.valves == "own":
                raise ParamError("key 'drive_channel' [-]: expected inverter = 'cia402' or "
                                 "valves = 'mapped' (the own protocol stays on 'channel'), "
                                 f"but got drive_channel = {self.drive_channel!r} with neither")
            if (self.drive_interface or self.interface, self.drive_channel) == (
                    self.interface, self.channel):
                raise ParamError(f"key 'drive_channel' [-]: expected a bus other than "
                                 f"'channel', but got {self.drive_channel!r} twice")
        elif self.drive_interface:
            raise ParamError(f"key 'drive_interface' [-]: expected it only with a "
                             f"drive_channel, but got {self.drive_interface!r} without one")
        if self.valve_channel:
            if self.valves != "mapped":
                raise ParamError(f"key 'valve_channel' [-]: expected valves = 'mapped', but "
                                 f"got valve_channel = {self.valve_channel!r} with valves = "
                                 f"{self.valves!r}")
            vbus = (self.valve_interface or self.drive_interface or self.interface,
                    self.valve_channel)
            others = {(self.interface, self.channel)}
            if self.drive_channel:
                others.add((self.drive_interface or self.interface, self.drive_channel))
            if vbus in others:
                raise ParamError(f"key 'valve_channel' [-]: expected a bus other than "
                                 f"'channel' and 'drive_channel', but got "
                                 f"{self.valve_channel!r} again")
        elif self.valve_interface:
            raise ParamError(f"key 'valve_interface' [-]: expected it only with a "
                             f"valve_channel, but got {self.valve_interface!r} without one")


def _names(table: Mapping[str, object]) -> str:
    """The names of a backend table for a message: 'own' or 'cia402'."""
    return " or ".join(repr(k) for k in table)


class _JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return json.dumps({"t": round(record.created, 6), "level": record.levelname,
                           "logger": record.name, "msg": record.getMessage()})


def _setup_logging(fmt: str) -> None:
    h = logging.StreamHandler(sys.stderr)
    h.setFormatter(_JsonFormatter() if fmt == "json" else
                   logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.INFO, handlers=[h], force=True)


def _config(args: argparse.Namespace) -> DaemonConfig:
    base: dict[str, object] = {}
    if args.config is not None:
        cfg = load_toml(DaemonConfig, args.config)
        base = {k: getattr(cfg, k) for k in DaemonConfig.__dataclass_fields__}
    for k in ("interface", "channel", "params", "period", "inverter", "inverter_node_id",
              "valves", "valve_mapping", "drive_interface", "drive_channel",
              "valve_interface", "valve_channel"):
        v = getattr(args, k, None)
        if v is not None:
            base[k] = str(v) if k == "params" else v
    if getattr(args, "lockstep", False):
        base["lockstep"] = True
    return load(DaemonConfig, base, source=str(args.config or "<flags>"))


def make_step(params_path: str = "") -> ControllerStep:
    """The composed pure controller step, with its state, for the loop (a StepFn)."""
    return ControllerStep(load_params(Path(params_path) if params_path else None))


def cia402_config(cfg: DaemonConfig) -> Cia402Config:
    """The CiA 402 backend's settings from the daemon's."""
    return Cia402Config(
        node_id=cfg.inverter_node_id, eds=cfg.inverter_eds, mode=cfg.inverter_mode,
        velocity_unit=cfg.inverter_velocity_unit, heartbeat_timeout=cfg.heartbeat_timeout,
        sync_producer=not cfg.lockstep, dc_current_object=cfg.inverter_dc_current_object)


def drive_settings(cfg: DaemonConfig) -> DriveSettings:
    """What the drive backends need of the daemon's settings."""
    return DriveSettings(period=cfg.period, cia402=cia402_config(cfg),
                         valve_mapping=cfg.valve_mapping)


def make_io(bus: can.BusABC, cfg: DaemonConfig, drive_bus: can.BusABC | None = None,
            valve_bus: can.BusABC | None = None) -> BusIO:
    """The loop's I/O edge with the configured drive backends (mappings validated here);
    ``drive_bus``: the drives' own bus (``drive_channel``), ``valve_bus`` the valve
    driver's (``valve_channel``), if any."""
    # a second sender of the host's request trips HOLD; in real time one sender's frames
    # may bunch within a period, in lockstep periods are exact
    guard = GuardParams(allow_bunching=not cfg.lockstep) if cfg.source_guard else None
    echoes = cfg.interface == "udp_multicast"  # it loops a node's own frames back to it
    ds = drive_settings(cfg)
    return BusIO(bus, inverter=inverter_factory(cfg.inverter, ds),
                 valves=valve_factory(cfg.valves, ds), drive_bus=drive_bus,
                 valve_bus=valve_bus, source_guard=guard, bus_echoes=echoes)


def _run(args: argparse.Namespace) -> int:
    cfg = _config(args)
    _setup_logging(cfg.log_format)
    step = make_step(cfg.params)  # parameters validated before the bus is touched
    tools = DaemonTools.from_args(args, step, cfg.params)  # --live checked here, too
    # the backends' modules imported and a bad mapping file found before the bus is touched
    ds = drive_settings(cfg)
    inverter_factory(cfg.inverter, ds)
    valve_factory(cfg.valves, ds)
    # the black box (--record): its file opened before the bus is touched
    box = BlackBox(args.record) if args.record is not None else None
    try:
        bus, dbus, vbus = open_buses(
            cfg.interface, cfg.channel, drive_interface=cfg.drive_interface,
            drive_channel=cfg.drive_channel, valve_interface=cfg.valve_interface,
            valve_channel=cfg.valve_channel)
    except EhaError:
        if box is not None:
            box.abort()
        raise
    if box is not None:  # every frame of every bus, received and sent
        bus = box.wrap(bus) or bus
        dbus, vbus = box.wrap(dbus), box.wrap(vbus)
    extra = [b for b in (dbus, vbus) if b is not None]  # the drive and valve buses
    try:
        io = make_io(bus, cfg, dbus, vbus)
        # frames read during the drives' start-up (none without one: the own protocol)
        early = start_backends(io, timeout=cfg.startup_timeout,
                               now=(lambda: 0.0) if cfg.lockstep else time.monotonic)
    except EhaError:
        for b in (bus, *extra):
            b.shutdown()
        if box is not None:
            box.close()
        raise

    def _watchdog() -> None:
        sd_notify("WATCHDOG=1")

    loop = ControlLoop(io, step, period=cfg.period, watchdog=_watchdog,
                       keep_step_times=args.stats is not None,
                       period_sync=cfg.input_deadline if cfg.period_sync else None,
                       busy_poll=cfg.busy_poll)

    def _stop(signum: int, frame: object) -> None:
        log.info("signal %d: going to HOLD and stopping", signum)
        loop.stop_event.set()

    # restored on return: an in-process caller (a test, a forked worker) keeps its own
    old_handlers = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    isolated: dict[int, set[int]] = {}
    if not cfg.lockstep:
        if cfg.isolate_cpu:
            isolated = isolate_cpu(cfg.cpu)
            log.info("CPU %d isolated: %d other tasks moved off it for the run", cfg.cpu,
                     len(isolated))
        realtime_setup(None if cfg.cpu < 0 else cfg.cpu,
                       polling_priority(cfg.priority, cfg.busy_poll))
    else:
        for msg in early:  # e.g. the host's first SYNC, sent while the drives started
            loop.on_message_lockstep(msg)
    log.info("controller on %s:%s%s, period %.4f s, %s", cfg.interface, cfg.channel,
             (f", drives on {cfg.drive_interface or cfg.interface}:{cfg.drive_channel}"
              if cfg.drive_channel else "") + (f", valve driver on {cfg.valve_channel}"
                                               if cfg.valve_channel else ""), cfg.period,
             "lockstep" if cfg.lockstep else "real time")
    sd_notify("READY=1")
    print("controller ready", flush=True)
    t0 = time.monotonic()
    try:
        tools.attach(loop)
        stats = (loop.run_lockstep(max_steps=args.max_steps) if cfg.lockstep
                 else loop.run_realtime(duration=args.duration))
    finally:
        loop.hold()
        tools.close()
        io.inverter.stop()
        io.valves.stop()
        sd_notify("STOPPING=1")
        for b in (bus, *extra):
            b.shutdown()
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        restore_affinity(isolated)
        record = box.close() if box is not None else None
    log.info("stopped after %d steps in %.1f s: overruns=%d drops=%s", stats.steps,
             time.monotonic() - t0, stats.overruns, dict(io.rx.drops))
    if args.stats is not None:
        summary = {**stats.summary(), "drops": dict(io.rx.drops)}
        if record is not None:
            summary["record"] = record
        write_atomic(args.stats, json.dumps(summary) + "\n")
    return 0


def _check(args: argparse.Namespace) -> int:
    cfg = _config(args)
    load_params(Path(cfg.params) if cfg.params else None)
    ds = drive_settings(cfg)
    backend_class("valves", cfg.valves).check_settings(ds)
    backend_class("inverter", cfg.inverter).check_settings(ds)
    print("ok")
    return 0


def _add_tool_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """``jog`` (eha_ctrl.jog) and ``reload`` (SIGHUP to a running daemon)."""
    from eha_ctrl.jog import add_parser

    add_parser(sub)
    from eha_ctrl.fmu_cli import add_parser as add_fmu_parser

    add_fmu_parser(sub)
    p = sub.add_parser("reload", help="re-read the daemon's parameter file (SIGHUP)")
    p.add_argument("--pid", type=int, required=True, help="the daemon's process ID")


def _tool(args: argparse.Namespace) -> int:
    if args.cmd == "jog":
        from eha_ctrl.jog import jog_main

        return jog_main(args)
    from eha_ctrl.reload import send_reload

    send_reload(args.pid)
    print(f"reload requested of process {args.pid}; the daemon logs the outcome")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="eha-ctrl", description="EHA controller daemon")
    ap.add_argument("--version", action="version", version=f"eha-ctrl {project_version()}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "check"):
        p = sub.add_parser(name)
        p.add_argument("--config", type=Path, help="daemon TOML (see DaemonConfig)")
        add_bus_arguments(p, note=" (overrides the config)")
        p.add_argument("--params", help="controller parameter file")
        p.add_argument("--period", type=float, help="control period [s]")
        p.add_argument("--lockstep", action="store_true", help="step on SYNC frames")
        p.add_argument("--inverter", help="inverter protocol: own or cia402")
        p.add_argument("--inverter-node-id", type=int, help="CiA 402 node ID (1..127)")
        p.add_argument("--valves", help="valve-driver protocol: own or mapped")
        p.add_argument("--valve-mapping", help="valves = mapped: the mapping TOML")
        if name == "run":
            p.add_argument("--duration", type=float, help="stop after this many seconds")
            p.add_argument("--max-steps", type=int, help="lockstep: stop after this many steps")
            p.add_argument("--stats", type=Path, help="write loop statistics (JSON) at exit")
            p.add_argument("--record", type=Path, metavar="FILE",
                           help="record every frame sent and received (format by suffix: "
                           f"{', '.join(RECORD_FORMATS)}; written at exit, atomically)")
            add_live_arguments(p)
    _add_tool_parsers(sub)
    args = ap.parse_args(None if argv is None else list(argv))
    try:
        if args.cmd == "fmu":
            from eha_ctrl.fmu_cli import fmu_main

            return fmu_main(args)
        if args.cmd in ("jog", "reload"):
            return _tool(args)
        return _run(args) if args.cmd == "run" else _check(args)
    except EhaError as exc:
        print(f"eha-ctrl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
