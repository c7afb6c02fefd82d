"""``eha-ctrl jog``: the key handling, and jog frames moving the simulated rig.

The rig and the controller daemon's loop run in lockstep with direct calls
(:mod:`hil.harness.direct`'s hub); the jog's sleep advances them period by period, so the
run is deterministic and takes no wall-clock time.
"""

from __future__ import annotations

import math
import os

import can
import pytest

from eha_ctrl.cli import main, make_step
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.jog import RESET_FRAMES, Jogger, JogState, decode_keys, on_key, request_of
from eha_ctrl.loop import BusIO, ControlLoop
from eha_ctrl.types import Fault
from hil.harness.direct import DirectBus, _Hub
from hil.harness.rig_process import RigProcess
from hil.plant import Plant

PERIOD = 1e-3


@pytest.mark.parametrize(("key", "start", "v", "reset", "quit_"), [
    ("up", 0.0, 0.01, 0, False),
    ("+", 0.095, 0.1, 0, False),  # clamped to v_max
    ("down", 0.0, -0.01, 0, False),
    ("-", -0.1, -0.1, 0, False),
    (" ", 0.05, 0.0, 0, False),
    ("r", 0.05, 0.0, RESET_FRAMES, False),
    ("q", 0.05, 0.0, 0, True),
    ("x", 0.05, 0.05, 0, False),  # unknown keys change nothing
])
def test_keys(key: str, start: float, v: float, reset: int, quit_: bool) -> None:
    st, q = on_key(JogState(v=start), key, step=0.01, v_max=0.1)
    assert (st.v, st.reset, q) == (pytest.approx(v), reset, quit_)
    assert math.isnan(st.x_ref)


def test_decode_keys_and_request() -> None:
    assert decode_keys("\x1b[A\x1b[B r q") == ["up", "down", " ", "r", " ", "q"]
    r = request_of(JogState(v=0.0, x_ref=0.12, reset=2))
    assert (r.v, r.x_ref, r.reset) == (0.0, 0.12, True)


class LockstepRig:
    """Rig and daemon loop on a direct-call hub; ``sleep`` advances them."""

    def __init__(self) -> None:
        self.hub = _Hub()
        self.rig = RigProcess(DirectBus(self.hub, "rig"), Plant(x0=0.1, force0=-20e3))
        self.loop = ControlLoop(BusIO(DirectBus(self.hub, "ctrl")), make_step())
        self.host = Transmitter(DirectBus(self.hub, "host"))
        self.jog_bus = DirectBus(self.hub, "jog")
        self.hub.handlers = {"rig": self.rig.on_message, "ctrl": self.loop.on_message_lockstep,
                             "host": lambda m: None, "jog": lambda m: None}
        self.k = 0
        self.codec = Codec()

    def clock(self) -> float:
        return self.k * PERIOD

    def sleep(self, dt: float) -> None:
        for _ in range(max(1, round(dt / PERIOD))):
            self.hub.t = self.k * PERIOD
            self.host.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -20e3})
            self.host.send("HOST_Sync", {"Sync_Counter": self.k % 256})
            self.hub.pump()
            self.k += 1

    def x(self) -> float:
        """The last rod position the rig sent [m]."""
        mid = self.codec.message("SENS_Motion").frame_id
        last = [m for m in self.hub.log if m.arbitration_id == mid][-1]
        return float(self.codec.decode(mid, last.data)[1]["Motion_RodPosition"])


def test_jog_moves_the_rig_in_the_requested_direction() -> None:
    r = LockstepRig()
    jog = Jogger(r.jog_bus, clock=r.clock, sleep=r.sleep)
    assert jog.cycle == pytest.approx(0.01)  # HOST_MotionReq's cycle time in the DBC
    r.sleep(0.02)  # no request yet: HOLD (stale request), left by a reset
    assert r.loop.last_status is not None and r.loop.last_status.hold
    jog.run(lambda s: (s, False), JogState(reset=RESET_FRAMES), duration=0.05)
    assert not r.loop.last_status.hold
    x0 = r.x()
    jog.run(lambda s: (s, False), JogState(v=0.05), duration=0.6)
    r.sleep(0.1)
    x1 = r.x()
    assert 0.005 < x1 - x0 < 0.05 * 0.6 + 1e-3  # extended, at most at the request
    jog.run(lambda s: (s, False), JogState(v=-0.05), duration=0.6)
    r.sleep(0.1)
    x2 = r.x()
    assert 0.005 < x1 - x2 < 0.05 * 0.6 + 1e-3  # retracted
    # the last request was zero velocity: it stands still
    r.sleep(0.3)
    x3 = r.x()
    r.sleep(0.2)
    assert abs(r.x() - x3) < 1e-4
    assert not any(r.loop.io.rx.drops.values())  # every frame passed the E2E check
    # with no request any more (the jog ended) the daemon holds for the stale request only
    assert r.loop.last_status is not None and r.loop.last_status.hold
    assert r.loop.last_status.faults == Fault.STALE_REQUEST


def test_jog_command_on_a_virtual_bus() -> None:
    ch = f"jog-{os.getpid()}"
    rx = can.Bus(interface="virtual", channel=ch, fd=True)
    try:
        assert main(["jog", "--interface", "virtual", "--channel", ch, "--velocity", "0.05",
                     "--for", "0.05"]) == 0
        frames = []
        while (m := rx.recv(timeout=0.2)) is not None:
            frames.append(m)
    finally:
        rx.shutdown()
    codec = Codec()
    sig = [codec.decode(m.arbitration_id, m.data)[1] for m in frames]
    assert 3 <= len(sig) <= 8  # 50 ms at 10 ms, and the final stop
    assert all(s["MotReq_Velocity"] == pytest.approx(0.05, abs=1e-3) for s in sig[:-1])
    assert sig[-1]["MotReq_Velocity"] == 0.0
    assert [s["MotReq_Counter"] for s in sig] == list(range(len(sig)))


def test_jog_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["jog", "--interface", "virtual", "--channel", "x", "--velocity", "3"]) == 2
    assert "--velocity [m/s]: expected -1.0 <= value <= 1.0, but got 3.0" in \
        capsys.readouterr().err
