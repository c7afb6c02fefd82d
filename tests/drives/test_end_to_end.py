"""The CiA 402 inverter and the DBC-mapped valve driver on the bus, end to end.

The controller side is the daemon's I/O edge with the real-drive backends; the rig side
the CiA 402 firmware model (canopen LocalNode, the project's EDS) and the vendor valve
driver model. Lockstep with direct calls (deterministic), and once over python-can
``virtual`` (threads), which must give the same frames.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import harness as H  # noqa: E402

from eha_ctrl.drives import DriveError, start_backends  # noqa: E402
from eha_ctrl.drives.cia402 import PowerState, cia402_factory  # noqa: E402
from eha_ctrl.loop import BusIO  # noqa: E402
from firmware_model import slots as L  # noqa: E402
from firmware_model.cia402 import ERR_OVERCURRENT, Cia402Drive  # noqa: E402

N = 300


def v_of(t: float) -> float:
    return 0.03 if t > 0.05 else 0.0


def f_of(t: float) -> float:
    return -20e3


@pytest.fixture(scope="module")
def both() -> tuple:
    return H.run_profile(v_of, f_of, N, x0=0.1, inverter="cia402", valves=H.MAPPED)


def test_start_up_configures_and_enables_the_drive(both: tuple) -> None:
    res, parts = both
    inv = parts.loop.io.inverter
    drive = parts.rig.nodes.devices[0]
    assert inv.ready and not inv.error
    assert inv.rated_torque == pytest.approx(20.0)  # read from 0x6076
    assert drive.mode == 9  # CSV written by SDO, read back from 0x6061
    assert drive.nmt == 5
    # power state machine: Shutdown, Switch on, Enable operation -> enabled from period 3
    assert list(res.cmd[:4, L.C_ENABLE]) == [0.0, 0.0, 0.0, 1.0]
    assert inv.power_state == PowerState.OPERATION_ENABLED
    assert inv.counts["tpdo1"] == N and inv.counts["rpdo"] == N
    assert inv.counts["tpdo2"] == N // 10
    assert inv.counts["heartbeat"] >= N // 10


def test_the_actuator_moves_as_with_the_own_protocol(both: tuple) -> None:
    res, _ = both
    ref, _ = H.run_profile(v_of, f_of, N, x0=0.1)
    assert res.x[-1] - res.x[0] > 0.003  # it moved
    assert np.max(np.abs(res.x - ref.x)) < 2e-5  # [m]: resolution, not behaviour
    assert np.array_equal(res.status_of("live"), ref.status_of("live"))


def test_frames_on_the_bus_are_the_drives_not_the_project_ones(both: tuple) -> None:
    _, parts = both
    ids = {m.arbitration_id for m in parts.frames}
    assert 0x100 not in ids and 0x110 not in ids  # CTRL_InverterCmd / CTRL_ValveCmd
    assert 0x200 not in ids and 0x210 not in ids  # INV_Status / VALVE_Status
    assert {0x205, 0x185, 0x285, 0x705, 0x0CEF8027, 0x0CFF2080, 0x18FF2180} <= ids


def test_drive_fault_is_state_3_until_reset_then_the_drive_comes_back() -> None:
    seen = []

    def hook(k: int, p: H.Rig) -> None:
        p.rig.nodes.device_faults = L.FAULT_INVERTER if 100 <= k < 110 else 0
        p.reset = k >= 200
        seen.append(p.loop.io.inverter.feedback(k * 1e-3).state)

    res, parts = H.run_profile(v_of, f_of, 260, x0=0.1, inverter="cia402", hook=hook)
    inv = parts.loop.io.inverter
    assert seen[100] == 1 and set(seen[101:201]) == {3}  # latched in the drive until reset
    assert (ERR_OVERCURRENT, 1) in inv.emcy
    assert seen[-1] == 1 and inv.power_state == PowerState.OPERATION_ENABLED
    assert all(res.cmd[102:200, L.C_ENABLE] == 0.0)  # torque off while in fault


def test_heartbeat_loss_is_state_3_and_disables_the_drive() -> None:
    seen = []

    def hook(k: int, p: H.Rig) -> None:
        drive: Cia402Drive = p.rig.nodes.devices[0]
        drive.heartbeat_enabled = not 100 <= k < 150
        p.reset = k >= 200
        seen.append(p.loop.io.inverter.feedback(k * 1e-3).state)

    res, parts = H.run_profile(v_of, f_of, 230, x0=0.1, inverter="cia402", hook=hook)
    first = seen.index(3)
    # last heartbeat at period 100 at the latest; consumer time 50 ms; 1 ms detection step
    assert 140 <= first <= 152
    assert set(seen[first:200]) == {3}  # latched although the heartbeat is back at 150
    assert res.cmd[first + 3, L.C_ENABLE] == 0.0  # the backend shut the drive down
    assert seen[-1] == 1


def test_supervisor_holds_on_a_drive_fault() -> None:
    def hook(k: int, p: H.Rig) -> None:
        p.rig.nodes.device_faults = L.FAULT_INVERTER if k >= 100 else 0

    res, _ = H.run_profile(v_of, f_of, 130, x0=0.1, inverter="cia402", hook=hook)
    assert res.status_of("hold")[120] == 1


def test_start_up_fails_on_the_wrong_product_and_names_the_object() -> None:
    def spoil(drive: Cia402Drive) -> None:
        drive.node.data_store.setdefault(0x1018, {})[2] = (0x1234).to_bytes(4, "little")

    err = _start_with(spoil)
    assert "0x1018:2 product code: expected product code 0x00000402 (EDS), but got " \
           "0x00001234" in err


def test_start_up_fails_when_the_mode_is_not_supported() -> None:
    def spoil(drive: Cia402Drive) -> None:
        drive.node.data_store.setdefault(0x6502, {})[0] = (1 << 2).to_bytes(4, "little")

    assert "0x6502 supported drive modes: expected drive mode csv supported" in _start_with(spoil)


def test_no_drive_on_the_bus_times_out_naming_the_step() -> None:
    import can

    bus = can.Bus(interface="virtual", channel=f"nodrive-{os.getpid()}", fd=True)
    try:
        io = BusIO(bus, inverter=cia402_factory(node_id=5, sdo_timeout=0.05))
        with pytest.raises(DriveError, match=r"boot-up message: expected an answer within"):
            start_backends(io, timeout=2.0)
    finally:
        bus.shutdown()


def _start_with(spoil) -> str:  # type: ignore[no-untyped-def]
    from eha_ctrl.io.codec import Codec
    from hil.harness.direct import DirectBus, _Hub

    hub = _Hub()
    drive = Cia402Drive(DirectBus(hub, "rig"), 5)
    spoil(drive)
    io = BusIO(DirectBus(hub, "ctrl"), Codec(), inverter=cia402_factory(node_id=5))  # type: ignore[arg-type]
    hub.handlers = {"rig": drive.on_frame, "ctrl": lambda m: io.feed(m, 0.0)}
    io.inverter.start(0.0)
    hub.pump()
    assert not io.inverter.ready
    return io.inverter.error


def test_virtual_bus_gives_the_same_frames_as_direct_calls(both: tuple) -> None:
    _, parts = both
    ids = {0x205, 0x185, 0x285, 0x0CEF8027, 0x0CFF2080, 0x220, 0x230, 0x300}
    ref = [(m.arbitration_id, bytes(m.data)) for m in parts.frames if m.arbitration_id in ids]
    seen, loop = H.run_virtual(v_of, f_of, N, x0=0.1, channel=f"drives-{os.getpid()}")
    got = [(m.arbitration_id, bytes(m.data)) for m in seen if m.arbitration_id in ids]
    assert loop.stats.steps == N
    assert len(got) >= len(ref) - 8  # the last period's frames may still be in flight
    assert got == ref[:len(got)]


def test_profile_velocity_mode_ramps_at_the_profile_acceleration() -> None:
    res, parts = H.run_profile(v_of, f_of, 200, x0=0.1, inverter="cia402-pv")
    drive = parts.rig.nodes.devices[0]
    assert drive.mode == 3
    ref, _ = H.run_profile(v_of, f_of, 200, x0=0.1, inverter="cia402")
    # 4e5 rpm/s: the ramp limits a speed step by at most 42 rad/s per period
    assert np.max(np.abs(np.diff(res.cmd[:, L.C_SPEED]))) <= 4e5 * H.RPM_PER_S + 1e-9
    assert abs(res.x[-1] - ref.x[-1]) < 2e-4
