"""The simulated rig in real time answers the controller's SYNC like real sensor nodes."""

from __future__ import annotations

import os
import threading
import time

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.loop import INPUT_FRAMES
from firmware_model.nodes import RigNodes
from hil.harness.rig_process import SYNC_FALLBACK, RigProcess
from hil.plant import Plant

CODEC = Codec()


def _drain(bus: can.BusABC) -> list[str]:
    out = []
    while (m := bus.recv(timeout=0.05)) is not None:
        out.append(CODEC.message(m.arbitration_id).name)
    return out


def test_rig_answers_each_sync_with_one_sensor_set() -> None:
    tag = f"rig-sync-{os.getpid()}"
    rig_bus, host = (can.Bus(interface="virtual", channel=tag, fd=True) for _ in range(2))
    try:
        rig = RigProcess(rig_bus, Plant(x0=0.1))
        t = time.monotonic()
        rig._step_realtime(t)  # no SYNC yet: the nodes send after the plant period
        assert sorted(_drain(host)) == sorted(INPUT_FRAMES)
        sync = Transmitter(None, CODEC).frame("HOST_Sync", {"Sync_Counter": 1})
        assert rig.on_message_realtime(sync, t + 0.3e-3)
        assert sorted(_drain(host)) == sorted(INPUT_FRAMES)  # one set, sampled on SYNC
        rig._step_realtime(t + 1e-3)  # the plant runs on; SYNCs come: it sends nothing itself
        assert _drain(host) == []
        assert rig.stats.syncs == 1 and rig.stats.periods == 2
        rig._step_realtime(t + (SYNC_FALLBACK + 1) * rig.plant.period)  # the SYNCs stopped
        assert sorted(_drain(host)) == sorted(INPUT_FRAMES)
    finally:
        rig_bus.shutdown()
        host.shutdown()


class _Timeouts:
    """A reader that records the timeout of every ``recv``."""

    def __init__(self, inner: can.BusABC) -> None:
        self.inner = inner
        self.timeouts: list[float | None] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self.timeouts.append(timeout)
        return self.inner.recv(timeout=timeout)


def test_a_polling_rig_never_sleeps_in_its_bus_and_still_answers_sync() -> None:
    """``hil rig --busy-poll``: every wait polls (timeout 0); SYNCs are still answered."""
    tag = f"rig-poll-{os.getpid()}"
    rig_bus, host = (can.Bus(interface="virtual", channel=tag, fd=True) for _ in range(2))
    try:
        rig = RigProcess(rig_bus, Plant(x0=0.1))
        rig.busy_poll = True
        reader = _Timeouts(rig_bus)
        rig.reader = reader  # type: ignore[assignment]
        Plant(x0=0.1).step(RigNodes(None).command())  # compiled code loaded before the run
        thread = threading.Thread(target=rig.run_realtime, kwargs={"duration": 60.0})
        thread.start()
        try:
            while rig.stats.periods < 2:  # a plant period to sample from, then the SYNC
                time.sleep(0.001)
            host.send(Transmitter(None, CODEC).frame("HOST_Sync", {"Sync_Counter": 1}))
            while rig.stats.syncs < 1 and thread.is_alive():
                time.sleep(0.001)
        finally:
            rig.stop_event.set()
            thread.join(timeout=30)
        assert rig.stats.syncs == 1
        assert reader.timeouts and set(reader.timeouts) == {0.0}
    finally:
        rig_bus.shutdown()
        host.shutdown()
