"""The daemon (``eha-ctrl run``) with a CiA 402 inverter and the mapped valve driver,
in lockstep on python-can ``virtual``: rig and host in threads, the daemon in this one."""

from __future__ import annotations

import os
import threading

import can

from eha_ctrl.cli import main
from eha_ctrl.drives.mapped import example_mapping
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Request
from hil.harness.rig_process import RigProcess, make_nodes
from hil.plant import Plant

N = 120


def test_daemon_starts_the_drives_and_runs_lockstep(tmp_path) -> None:
    ch = f"daemon-{os.getpid()}"
    rbus = can.Bus(interface="virtual", channel=ch, fd=True)
    hbus = can.Bus(interface="virtual", channel=ch, fd=True)
    plant = Plant(x0=0.1, force0=-20e3)
    rig = RigProcess(rbus, plant, make_nodes(rbus, plant, inverter="cia402",
                                             valves=f"mapped:{example_mapping()}"))
    out: dict[str, object] = {"status": 0, "error": ""}

    def host() -> None:
        tx = Transmitter(hbus, Codec())
        try:
            while True:  # the daemon's NMT start of node 5 ends its start-up
                m = hbus.recv(timeout=30)
                assert m is not None, "no NMT start from the daemon"
                if m.arbitration_id == 0 and bytes(m.data) == b"\x01\x05":
                    break
            for k in range(N):
                tx.send(MOTION_REQ, motion_request_signals(Request(v=0.03)))
                tx.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -20e3})
                tx.send("HOST_Sync", {"Sync_Counter": k})
                while True:
                    m = hbus.recv(timeout=30)
                    assert m is not None, f"period {k}: no CTRL_Status"
                    if m.arbitration_id == 0x300:
                        out["status"] = int(out["status"]) + 1  # type: ignore[call-overload]
                        break
        except AssertionError as exc:
            out["error"] = str(exc)

    threads = [threading.Thread(target=rig.run_lockstep, kwargs={"max_periods": N,
                                                                 "idle_timeout": 30}),
               threading.Thread(target=host)]
    for th in threads:
        th.start()
    try:
        rc = main(["run", "--interface", "virtual", "--channel", ch, "--lockstep",
                   "--max-steps", str(N), "--inverter", "cia402", "--valves", "mapped",
                   "--valve-mapping", str(example_mapping())])
    finally:
        for th in threads:
            th.join(timeout=60)
        rbus.shutdown()
        hbus.shutdown()
    assert rc == 0
    assert out["error"] == ""
    assert out["status"] == N
    assert rig.stats.periods == N
    assert plant.y[0] > 0.1  # the rod moved out
