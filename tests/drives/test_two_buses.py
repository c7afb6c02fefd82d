"""The drives on buses of their own: machine bus + drive bus (+ valve bus), read in
kernel order.

Host, controller and rig in lockstep over python-can ``virtual`` channels (three threads):
every stream gives the frames of the one-hub direct run, each frame goes on its own bus
only, and the merged reader keeps causal order. The separate-process variant over vcan0,
vcan1 and vcan2 runs in the vcan VM (tests/bus/test_drive_replay.py).
"""

from __future__ import annotations

import os
import threading

import can
import numpy as np
import pytest

from eha_ctrl.cli import DaemonConfig, make_step
from eha_ctrl.drives import load_mapping, start_backends
from eha_ctrl.drives.buses import MergedReader
from eha_ctrl.errors import ParamError
from eha_ctrl.io.codec import Codec
from eha_ctrl.loop import BusIO, ControlLoop
from eha_ctrl.paramfile import load
from firmware_model.nodes import RigNodes
from hil.harness.bus_runner import BusRunner, HostProfile
from hil.harness.direct import DriveSetup, run_direct
from hil.harness.rig_process import RigProcess, make_nodes
from hil.plant import Plant

N = 150
DRIVES = DriveSetup(inverter="cia402", valves="mapped")


def profile(n: int = N) -> HostProfile:
    t = np.arange(n) * 1e-3
    return HostProfile(v=np.where(t > 0.05, 0.03, 0.0), x=np.full(n, np.nan),
                       force=np.full(n, -20e3))


def streams(msgs: list[can.Message]) -> dict[int, list[bytes]]:
    out: dict[int, list[bytes]] = {}
    for m in msgs:
        out.setdefault(m.arbitration_id, []).append(bytes(m.data))
    return out


class _Log(can.Listener):
    def __init__(self) -> None:
        self.msgs: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.msgs.append(msg)


@pytest.mark.parametrize("valve_bus", [False, True], ids=["2 buses", "3 buses"])
def test_virtual_buses_give_the_direct_frames_each_on_its_bus(valve_bus: bool) -> None:
    ref = run_direct(profile(), Plant(x0=0.1, force0=-20e3), make_step(), drives=DRIVES)
    own_ids = {m.frame_id for m in Codec().db.messages}
    valve_ids = set(load_mapping(DRIVES.mapping_path).frame_ids())
    tag = f"{os.getpid()}-{valve_bus}"

    def buses(name: str) -> list[can.BusABC]:
        return [can.Bus(interface="virtual", channel=f"{name}-{tag}", fd=True)
                for _ in range(4)]  # rig, controller, host, spy

    mk, dk = buses("machine"), buses("drives")
    vk = buses("valves") if valve_bus else [None] * 4
    plant = Plant(x0=0.1, force0=-20e3)
    nodes = make_nodes(mk[0], plant, inverter="cia402", valves=DRIVES.rig_valves,
                       drive_bus=dk[0])
    rig = RigProcess(mk[0], plant, nodes, drive_bus=dk[0], valve_bus=vk[0])
    io = DRIVES.daemon_io(mk[1], drive_bus=dk[1], valve_bus=vk[1])
    loop = ControlLoop(io, make_step())
    log = _Log()
    runner = BusRunner(mk[2], drive_bus=dk[2], valve_bus=vk[2], listeners=[log],
                       answer=DRIVES.answer(Codec()), answer_timeout=20.0)
    rt = threading.Thread(target=rig.run_lockstep, kwargs={"idle_timeout": 10})
    rt.start()
    lt = None
    try:
        early = start_backends(io, timeout=20.0, now=lambda: 0.0)
        for m in early:
            loop.on_message_lockstep(m)
        lt = threading.Thread(target=loop.run_lockstep, kwargs={"idle_timeout": 10})
        lt.start()
        assert runner.run(profile()) == N
    finally:
        rig.stop_event.set()
        loop.stop_event.set()
        rt.join()
        if lt is not None:
            lt.join()
    on = {name: list(iter(lambda b=k[3]: b.recv(timeout=0), None)) if k[3] else []
          for name, k in (("machine", mk), ("drives", dk), ("valves", vk))}
    for b in (*mk, *dk, *vk):
        if b is not None:
            b.shutdown()
    assert all(m.arbitration_id in own_ids and not m.is_extended_id for m in on["machine"])
    inverter = [m for m in on["drives"] if m.arbitration_id not in valve_ids]
    assert inverter and not any(m.arbitration_id in own_ids and not m.is_extended_id
                                for m in on["drives"])
    valves = on["valves"] if valve_bus else on["drives"]
    assert {m.arbitration_id for m in valves} >= {0x0CEF8027, 0x0CFF2080}
    if valve_bus:
        assert all(m.arbitration_id in valve_ids for m in on["valves"])
        assert not any(m.arbitration_id in valve_ids for m in on["drives"])
    # the host's view of the run equals the direct run's, stream by stream
    got, want = streams(log.msgs), streams(ref)
    for fid in (0x185, 0x285, 0x205, 0x300, 0x230, 0x0CEF8027, 0x0CFF2080):
        assert got[fid] == want[fid], hex(fid)


def test_merged_reader_orders_by_receive_time() -> None:
    tag = os.getpid()
    a_tx, a_rx = (can.Bus(interface="virtual", channel=f"a-{tag}") for _ in range(2))
    b_tx, b_rx = (can.Bus(interface="virtual", channel=f"b-{tag}") for _ in range(2))
    try:
        for i in range(6):
            (a_tx if i % 2 else b_tx).send(can.Message(arbitration_id=i, data=b""))
        rd = MergedReader([a_rx, b_rx])
        got = [rd.recv(timeout=0.5) for _ in range(6)]
        assert [m.arbitration_id for m in got if m is not None] == list(range(6))
        assert rd.recv(timeout=0.01) is None
    finally:
        for b in (a_tx, a_rx, b_tx, b_rx):
            b.shutdown()


@pytest.mark.parametrize("keys, needle", [
    ({"drive_channel": "can1"}, "expected inverter = 'cia402' or valves = 'mapped'"),
    ({"drive_channel": "can0", "inverter": "cia402"}, "expected a bus other than 'channel'"),
    ({"drive_interface": "socketcan"}, "expected it only with a drive_channel"),
    ({"valve_channel": "can2", "inverter": "cia402"}, "expected valves = 'mapped'"),
    ({"valve_channel": "can1", "drive_channel": "can1", "inverter": "cia402",
      "valves": "mapped", "valve_mapping": "m.toml"}, "expected a bus other than"),
])
def test_bad_drive_bus_settings_name_the_key(keys: dict[str, str], needle: str) -> None:
    with pytest.raises(ParamError, match="drive_|valve_") as exc:
        load(DaemonConfig, {"channel": "can0", **keys}, source="d.toml")
    assert needle in str(exc.value)


def test_real_time_on_three_buses_runs_the_drives() -> None:
    """Real time: the backend produces the SYNC on the inverter's bus, the simulated drive
    answers with its TPDOs there; the valve driver's frames flow on its own bus."""
    from eha_ctrl.drives import mapped_factory
    from eha_ctrl.drives.cia402 import cia402_factory

    tag = f"rt-{os.getpid()}"
    m, d, v = ([can.Bus(interface="virtual", channel=f"{n}-{tag}", fd=True) for _ in range(2)]
               for n in ("machine", "drives", "valves"))
    plant = Plant(x0=0.1, force0=-20e3)
    Plant(x0=0.1).step(RigNodes(None).command())  # compile before the clock runs
    nodes = make_nodes(m[0], plant, inverter="cia402", valves=DRIVES.rig_valves,
                       lockstep=False, drive_bus=d[0])
    rig = RigProcess(m[0], plant, nodes, drive_bus=d[0], valve_bus=v[0])
    io = BusIO(m[1], Codec(), drive_bus=d[1], valve_bus=v[1],
                    # the rig is a thread here, stepping its plant in real time and sharing
                    # the GIL with the loop and the test: an SDO answer can take far longer
                    # than the 0.5 s a real drive gets (up to 0.9 s per exchange was seen,
                    # and once no answer within 5 s); the frames on the buses are what this
                    # test checks
                    inverter=cia402_factory(node_id=5, sync_producer=True, sdo_timeout=20.0),
                    valves=mapped_factory(DRIVES.mapping_path))
    loop = ControlLoop(io, make_step())
    rt = threading.Thread(target=rig.run_realtime, kwargs={"duration": 120.0})
    rt.start()
    inv = io.inverter
    try:
        start_backends(io, timeout=60.0)
        for _ in range(100):  # 0.2 s at a time until the drive has answered enough SYNCs
            loop.run_realtime(duration=0.2)
            if inv.counts["tpdo1"] > 100 and inv.counts["heartbeat"] > 5:
                break
    finally:
        rig.stop_event.set()
        rt.join()
        for b in (*m, *d, *v):
            b.shutdown()
    val = io.valves
    drv = nodes.devices[0]
    assert inv.ready and inv.counts["tpdo1"] > 100 and inv.counts["heartbeat"] > 5, (
        inv.counts, drv.counts, drv.nmt, rig.stats)
    assert val.drops == {"length": 0, "repeat": 0, "jump": 0}
    assert nodes.devices[1].drops == {}
