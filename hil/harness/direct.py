"""The host, the controller and the rig in one process, the bus replaced by direct calls.

The same three parts as over a bus (:class:`~hil.harness.bus_runner.BusRunner`'s frames,
:class:`~eha_ctrl.loop.ControlLoop`'s lockstep handler,
:class:`~hil.harness.rig_process.RigProcess`)
exchange the same DBC frames through :class:`DirectBus`, which delivers each frame
to every other node in the order sent, as one bus does. The result is bit-identical
to a lockstep run over a real bus; it is the reference the bus tests compare with.

:class:`DriveSetup` selects the drive protocols of both sides (the daemon's backends and
the rig's devices); a machine bus plus a drive bus carry the same frames in the same
order as this one hub, since every node answers only after all it waits for.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from eha_ctrl.errors import DriveError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import BusIO, ControlLoop, StepFn
from eha_ctrl.observe import LoopObserver
from hil.harness.bus_runner import HostProfile, answer_frames, period_frames
from hil.harness.rig_process import RigProcess, make_nodes
from hil.plant import Plant

#: the simulated inverter's DC link current object (can_db/eds/eha_inverter.eds)
SIM_DC_CURRENT_OBJECT = 0x2010


@dataclass(frozen=True)
class DriveSetup:
    """The drive protocols of a lockstep run: ``inverter`` "own" or "cia402" (at
    ``node_id``, TPDO2 with the DC current), ``valves`` "own" or "mapped" (``mapping``:
    the mapping TOML, default the shipped example)."""

    inverter: str = "own"
    valves: str = "own"
    mapping: str = ""
    node_id: int = 5

    @property
    def own(self) -> bool:
        return self.inverter == "own" and self.valves == "own"

    @property
    def mapping_path(self) -> str:
        if self.mapping:
            return self.mapping
        from eha_ctrl.drives.mapped import example_mapping

        return str(example_mapping())

    @property
    def rig_valves(self) -> str:
        """The rig's ``--valves`` value."""
        return f"mapped:{self.mapping_path}" if self.valves == "mapped" else "own"

    def daemon_settings(self) -> dict[str, Any]:
        """The daemon's configuration keys for these drives (lockstep)."""
        out: dict[str, Any] = {"inverter": self.inverter, "valves": self.valves}
        if self.inverter == "cia402":
            out["inverter_node_id"] = self.node_id
            out["inverter_dc_current_object"] = SIM_DC_CURRENT_OBJECT
        if self.valves == "mapped":
            out["valve_mapping"] = self.mapping_path
        return out

    def rig_args(self) -> list[str]:
        """The rig process's options for these drives."""
        return ["--inverter", self.inverter, "--inverter-node-id", str(self.node_id),
                "--valves", self.rig_valves]


    def answer(self, codec: Codec, period: float = 1e-3) -> dict[int, str]:
        """What the controller sends every period (the host waits for it)."""
        return answer_frames(codec, inverter=self.inverter, valves=self.rig_valves,
                             node_id=self.node_id, period=period)

    def daemon_io(self, bus: Any, period: float = 1e-3, drive_bus: Any = None,
                  valve_bus: Any = None) -> BusIO:
        """The daemon's I/O edge for these drives (``eha_ctrl.cli.make_io``), on ``bus``
        (and ``drive_bus``, ``valve_bus``)."""
        from eha_ctrl.cli import DaemonConfig, make_io
        from eha_ctrl.paramfile import load

        cfg = load(DaemonConfig, {**self.daemon_settings(), "lockstep": True,
                                  "period": period}, source="<DriveSetup>")
        io = make_io(bus, cfg, drive_bus, valve_bus)
        assert isinstance(io, BusIO)
        return io


@dataclass(frozen=True)
class PlantSetup:
    """The plant behind the rig's nodes: the built-in one on the rig file ``rig`` (default:
    the reference rig), or a user's co-simulation FMU ``fmu`` with the mapping ``map``
    (default: the project's own plant FMU's; :class:`hil.plant_fmu.external.FmuPlant`)."""

    fmu: str = ""
    map: str = ""
    rig: str = ""

    def rig_params(self) -> Any:
        """The rig file's parameters (the reference rig's without one): the cylinder's
        areas for a run rebuilt from its recording."""
        from hil.plant.params import load_rig

        return load_rig(self.rig or None)

    def make(self, x0: float, force0: float) -> Any:
        """The plant at rest at ``x0`` [m] under the rig force ``force0`` [N]."""
        from hil.harness.rig_process import make_plant
        from hil.plant import InitialConditions

        return make_plant(InitialConditions(x0=x0, force0=force0),
                          rig=Path(self.rig) if self.rig else None,
                          plant_fmu=Path(self.fmu) if self.fmu else None,
                          plant_map=Path(self.map) if self.map else None)

    def close(self, plant: Any) -> None:
        """Free an FMU plant made by :meth:`make`."""
        if self.fmu:
            plant.close()

    def rig_args(self) -> list[str]:
        """The rig process's options for this plant."""
        return ([*(["--plant-fmu", self.fmu] if self.fmu else []),
                 *(["--plant-map", self.map] if self.map else []),
                 *(["--rig", self.rig] if self.rig else [])])



def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def daemon_toml(settings: dict[str, Any]) -> str:
    """A daemon TOML (``eha-ctrl run --config``) of flat ``settings``."""
    return "".join(f"{k} = {_toml_value(v)}\n" for k, v in settings.items())


class DirectBus:
    """A bus stand-in: ``send`` queues a frame for every node but its sender."""

    def __init__(self, hub: _Hub, name: str) -> None:
        self.hub = hub
        self.name = name

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.hub.queue.append((self.name, msg))

    def recv(self, timeout: float | None = None) -> can.Message | None:  # pragma: no cover
        raise RuntimeError("DirectBus delivers by call, it is not polled")


class _Hub:
    def __init__(self) -> None:
        self.queue: deque[tuple[str, can.Message]] = deque()
        self.handlers: dict[str, Callable[[can.Message], object]] = {}
        self.log: list[can.Message] = []
        self.t = 0.0

    def pump(self) -> None:
        while self.queue:
            sender, msg = self.queue.popleft()
            msg.timestamp = self.t
            self.log.append(msg)
            for name, handler in self.handlers.items():
                if name != sender:
                    handler(msg)


def run_direct(profile: HostProfile, plant: Plant, step: StepFn,
               period: float = 1e-3, *, drives: DriveSetup | None = None,
               observer: LoopObserver | None = None,
               hub: _Hub | None = None) -> list[can.Message]:
    """Run ``profile`` in lockstep with direct calls; returns every frame in bus order.

    ``drives``: the drive protocols (default: the own protocol); their start-up runs first
    and its frames are part of the result. ``observer``: the loop's observer after each
    step (the live view, :mod:`eha_ctrl.observe`). ``hub``: the delivery order (default:
    every node gets a frame before any answer to it is delivered).
    """
    codec = Codec()
    hub = hub if hub is not None else _Hub()
    drives = drives if drives is not None else DriveSetup()
    rbus = DirectBus(hub, "rig")
    nodes = None if drives.own else make_nodes(
        rbus, plant, inverter=drives.inverter, inverter_node_id=drives.node_id,
        valves=drives.rig_valves)
    rig = RigProcess(rbus, plant, nodes)  # type: ignore[arg-type]
    cbus = DirectBus(hub, "ctrl")
    io = (BusIO(cbus, codec) if drives.own  # type: ignore[arg-type]
          else drives.daemon_io(cbus, period))
    loop = ControlLoop(io, step, period=period)
    loop.observer = observer
    host = Transmitter(DirectBus(hub, "host"), codec)
    hub.handlers = {"rig": rig.on_message, "ctrl": loop.on_message_lockstep,
                    "host": lambda m: None}
    if not drives.own:
        for b in (io.inverter, io.valves):
            b.start(0.0)
        hub.pump()
        for b in (io.inverter, io.valves):
            if b.error or not b.ready:
                raise DriveError(b.error or f"{type(b).__name__}: expected ready after the "
                                 f"start-up, but got no answer")
    for k in range(len(profile)):
        hub.t = k * period
        for name, sig in period_frames(profile.v[k], profile.x[k], profile.force[k], k):
            host.send(name, sig)
        hub.pump()
    return hub.log


def wall_clock() -> float:  # pragma: no cover - a hook for profiling
    return time.perf_counter()
