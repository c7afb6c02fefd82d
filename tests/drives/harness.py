"""Host, controller and rig in lockstep over a bus (direct calls or python-can ``virtual``),
with a selectable inverter ("own" / "cia402") and valve protocol ("own" / "mapped:PATH").

The controller side is the daemon's: :class:`~eha_ctrl.loop.BusIO` with the chosen
backends and ``ControlLoop.on_message_lockstep``; the rig side is ``RigProcess`` with
:func:`hil.harness.rig_process.make_nodes`. One row per period is recorded from the plant (true
velocity, position, pressures, the plant command) and the controller's status, so a run
gives the suite's :class:`~hil.harness.closed_loop.Result` and metrics for any protocol pair.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from eha_ctrl.cli import make_step
from eha_ctrl.drives import mapped_factory, start_backends
from eha_ctrl.drives.cia402 import cia402_factory
from eha_ctrl.drives.mapped import example_mapping
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import BusIO, ControlLoop
from firmware_model import slots as L
from hil.harness.bus_runner import period_frames
from hil.harness.closed_loop import STATUS_NAMES, Result
from hil.harness.direct import DirectBus, _Hub
from hil.harness.rig_process import RigProcess, make_nodes
from hil.plant import Plant

NODE_ID = 5
RPM_PER_S = 2 * 3.141592653589793 / 60 * 1e-3  # [rad/s per period] for 1 rpm/s
MAPPED = f"mapped:{example_mapping()}"

Hook = Callable[[int, "Rig"], None]


@dataclass
class Rig:
    """What a run is made of (hooks see it every period)."""

    rig: RigProcess
    loop: ControlLoop
    host: Transmitter
    reset: bool = False  #: MotReq_ResetHold sent this period
    frames: list[can.Message] = field(default_factory=list)


def backends(inverter: str, valves: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if inverter.startswith("cia402"):  # "cia402" (CSV) or "cia402-pv"
        mode = "pv" if inverter.endswith("-pv") else "csv"
        out["inverter"] = cia402_factory(node_id=NODE_ID, mode=mode)
    if valves.startswith("mapped:"):
        out["valves"] = mapped_factory(valves.partition(":")[2])
    return out


def _host_frames(host: Transmitter, v: float, force: float, k: int, reset: bool) -> None:
    for name, sig in period_frames(v, math.nan, force, k, reset):
        host.send(name, sig)


class _Recorder:
    def __init__(self, plant: Plant, n: int) -> None:
        self.plant = plant
        self.cmd = np.zeros((n, L.NC))
        self.k = 0
        self._step = plant.step
        plant.step = self.step  # type: ignore[method-assign]

    def step(self, c: np.ndarray) -> np.ndarray:
        if self.k < len(self.cmd):
            self.cmd[self.k] = c
        self.k += 1
        return self._step(c)


def run_profile(v_of: Callable[[float], float], f_of: Callable[[float], float], n: int, *,
                x0: float, inverter: str = "own", valves: str = "own",
                hook: Hook | None = None, period: float = 1e-3) -> tuple[Result, Rig]:
    """Run ``n`` periods in lockstep with direct calls; returns the result and the parts."""
    hub = _Hub()
    plant = Plant(x0=x0, force0=f_of(0.0))
    rbus = DirectBus(hub, "rig")
    rig = RigProcess(rbus, plant, make_nodes(rbus, plant, inverter=inverter.split("-")[0],
                                             inverter_node_id=NODE_ID, valves=valves))  # type: ignore[arg-type]
    codec = Codec()
    io = BusIO(DirectBus(hub, "ctrl"), codec, **backends(inverter, valves))  # type: ignore[arg-type]
    loop = ControlLoop(io, make_step(), period=period)
    host = Transmitter(DirectBus(hub, "host"), codec)
    parts = Rig(rig, loop, host)
    hub.handlers = {"rig": rig.on_message, "ctrl": loop.on_message_lockstep,
                    "host": lambda m: None}
    for b in (io.inverter, io.valves):
        b.start(0.0)
    hub.pump()
    for b in (io.inverter, io.valves):
        if getattr(b, "error", ""):
            raise AssertionError(b.error)
        assert getattr(b, "ready", True), f"{type(b).__name__} not ready after start-up"
    rec = _Recorder(plant, n)
    res = _run(parts, rec, v_of, f_of, n, period, hub, hook)
    parts.frames = hub.log
    return res, parts


def _run(parts: Rig, rec: _Recorder, v_of: Callable[[float], float],
         f_of: Callable[[float], float], n: int, period: float, hub: _Hub,
         hook: Hook | None) -> Result:
    plant = rec.plant
    t = period * np.arange(1, n + 1)
    v_case, f_case, vv, xx = (np.zeros(n) for _ in range(4))
    alg = np.zeros((n, L.NALG))
    meas = np.zeros((n, L.NM))
    status = np.zeros((n, len(STATUS_NAMES)))
    for k in range(n):
        tk = k * period
        hub.t = tk
        if hook is not None:
            hook(k, parts)
        v_case[k], f_case[k] = v_of(tk), f_of(tk)
        _host_frames(parts.host, v_case[k], f_case[k], k, parts.reset)
        hub.pump()
        vv[k], xx[k] = plant.y[L.V], plant.y[L.X]
        alg[k] = plant.alg
        meas[k] = plant.meas
        st = parts.loop.last_status
        if st is not None:
            status[k] = (st.live, st.requested, st.phase, st.faults, st.hold, st.v_req,
                         st.p_load, st.throttle_engaged, st.limits)
    return Result(t, v_case, f_case, vv, xx, alg, meas, rec.cmd[:n].copy(), status,
                  plant.energies())


def run_case(case: Any, inverter: str = "own", valves: str = "own",
             hook: Hook | None = None) -> tuple[dict[str, Any], Result]:
    """A suite case in lockstep (direct calls): (metrics, result)."""
    from hil.suite.metrics import evaluate

    n = int(round(case.duration / 1e-3))
    res, _ = run_profile(case.velocity, case.force, n, x0=case.spec.x0, inverter=inverter,
                         valves=valves, hook=hook)
    return evaluate(case, res), res


# ---------------------------------------------------------------- python-can virtual
def run_virtual(v_of: Callable[[float], float], f_of: Callable[[float], float], n: int, *,
                x0: float, inverter: str = "cia402", valves: str = MAPPED,
                channel: str = "drives") -> tuple[list[can.Message], ControlLoop]:
    """The same run over python-can ``virtual`` (three threads); returns every frame the
    host saw and the loop."""
    buses = [can.Bus(interface="virtual", channel=channel, fd=True, receive_own_messages=False)
             for _ in range(3)]
    plant = Plant(x0=x0, force0=f_of(0.0))
    rig = RigProcess(buses[0], plant, make_nodes(buses[0], plant, inverter=inverter,
                                                 inverter_node_id=NODE_ID, valves=valves))
    io = BusIO(buses[1], Codec(), **backends(inverter, valves))
    loop = ControlLoop(io, make_step())
    host = Transmitter(buses[2], Codec())
    seen: list[can.Message] = []
    rt = threading.Thread(target=rig.run_lockstep, kwargs={"idle_timeout": 10})
    rt.start()
    lt: threading.Thread | None = None
    try:
        start_backends(io, timeout=10.0)
        lt = threading.Thread(target=loop.run_lockstep, kwargs={"idle_timeout": 10})
        lt.start()
        for k in range(n):
            _host_frames(host, v_of(k * 1e-3), f_of(k * 1e-3), k, False)
            deadline = time.monotonic() + 10.0
            while loop.stats.steps < k + 1:
                msg = buses[2].recv(timeout=0.05)
                if msg is not None:
                    seen.append(msg)
                if time.monotonic() > deadline:
                    raise AssertionError(f"period {k}: no controller answer within 10 s")
        while (msg := buses[2].recv(timeout=0.2)) is not None:
            seen.append(msg)
    finally:
        rig.stop_event.set()
        loop.stop_event.set()
        rt.join()
        if lt is not None:
            lt.join()
        for b in buses:
            b.shutdown()
    return seen, loop

