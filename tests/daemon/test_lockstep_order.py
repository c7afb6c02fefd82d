"""Lockstep when a sensor node's answer overtakes the SYNC that caused it.

A bus hands a frame to its receivers one after another (python-can ``virtual`` copies it
into one queue after the other, UDP multicast gives no order across sockets), so the rig
can read ``HOST_Sync``, sample and send its sensor frames before the controller has that
SYNC. The controller must take them as that period's inputs: before, it discarded them at
the SYNC and waited for inputs that never came (the host's lockstep timeout).

The runs are the daemon's loop, the rig and its firmware nodes with direct calls (the
real parts; only the delivery order is chosen here, by the hub).
"""

from __future__ import annotations

import can
import pytest

from eha_ctrl.cli import make_step
from hil.harness.direct import DriveSetup, _Hub, run_direct
from hil.plant import Plant
from tests.bus.test_lockstep import profile

N = 150
SYNC = 0x080  # HOST_Sync
CTRL_IDS = {0x100, 0x110, 0x300}  # CTRL_InverterCmd, CTRL_ValveCmd, CTRL_Status


class AnswersFirst(_Hub):
    """``HOST_Sync`` reaches the nodes in turn, and whatever a node sends in answer
    reaches every node at once, before the SYNC reaches the nodes after it (the rig is
    first: it answers each SYNC before the controller has it). Every other frame, and
    each sender's frames among themselves, keep the bus order."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: dict[str, list[int]] = {}  #: frame IDs in the order each node got them

    def pump(self) -> None:
        while self.queue:
            self._deliver(*self.queue.popleft())

    def _deliver(self, sender: str, msg: can.Message) -> None:
        msg.timestamp = self.t
        self.log.append(msg)
        for name, handler in self.handlers.items():
            if name != sender:
                self.seen.setdefault(name, []).append(msg.arbitration_id)
                handler(msg)
                # the SYNC is the host's last frame of the period: the queue holds only
                # the answers to it
                while msg.arbitration_id == SYNC and self.queue:
                    self._deliver(*self.queue.popleft())


def _ctrl(frames: list[can.Message], ids: set[int]) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in frames if m.arbitration_id in ids]


@pytest.mark.parametrize("drives", [DriveSetup(), DriveSetup(inverter="cia402", valves="mapped")],
                         ids=["own", "cia402+mapped"])
def test_inputs_before_their_sync_give_the_ordered_run(drives: DriveSetup) -> None:
    prof = profile(N)
    ordered = run_direct(prof, Plant(x0=0.1, force0=-20e3), make_step(), drives=drives)
    hub = AnswersFirst()
    raced = run_direct(prof, Plant(x0=0.1, force0=-20e3), make_step(), drives=drives, hub=hub)
    # the race happened: the controller got the rig's first sensor frame before the SYNC
    seen = hub.seen["ctrl"]
    assert seen.index(0x220) < seen.index(SYNC)
    status = [m for m in raced if m.arbitration_id == 0x300]
    assert len(status) == N  # a step in every period, none lost to the reordering
    sent = CTRL_IDS if drives.own else {0x205, 0x0CEF8027, 0x300}  # RPDO1, valve command
    assert _ctrl(raced, sent) == _ctrl(ordered, sent)
