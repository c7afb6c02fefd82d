"""The source guard in the controller's receive path: the request is used only when it was
the period's single valid frame; a second sender trips the guard and the request becomes
absent; frames with the controller's own IDs are impersonation."""

from __future__ import annotations

import can
import pytest

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E
from eha_ctrl.io.guard import MOTION_REQ, GuardParams, RequestGuard
from eha_ctrl.io.host import motion_request_signals
from eha_ctrl.io.rx import Receiver
from eha_ctrl.types import Request

CODEC = Codec()
E2E_ = E2E(CODEC)
REQ_ID = CODEC.message(MOTION_REQ).frame_id


def _req(counter: int, v: float = 0.05) -> can.Message:
    data = E2E_.protect(MOTION_REQ, motion_request_signals(Request(v=v)), counter % 16)
    return can.Message(arbitration_id=REQ_ID, is_extended_id=False, is_fd=True, data=data)


def _rx(**kw: object) -> Receiver:
    return Receiver(CODEC, guard=RequestGuard(CODEC, GuardParams(**kw)))  # type: ignore[arg-type]


def test_the_request_is_held_until_the_period_ends():
    rx = _rx()
    assert rx.on_frame(_req(0), 0.0) == MOTION_REQ
    assert rx.store.age("MotReq_Velocity", 0.0) is None  # held, not yet used
    rx.end_period()
    assert rx.store.get("MotReq_Velocity", 0.0, 1.0) == pytest.approx(0.05)


def test_a_second_sender_is_never_used_and_trips_the_guard():
    rx = _rx()
    for k in range(5):  # a good period each, the request is live
        rx.on_frame(_req(k), k * 1e-3)
        rx.end_period()
    assert rx.store.get("MotReq_Velocity", 5e-3, 1.0) == pytest.approx(0.05)
    for k in range(5, 8):  # genuine frame + a replayed copy of it in each period
        rx.on_frame(_req(k), k * 1e-3)
        rx.on_frame(_req(k, v=-0.2), k * 1e-3)
        rx.end_period()
        assert rx.store.get("MotReq_Velocity", k * 1e-3, 1.0) != pytest.approx(-0.2)
    g = rx.guard
    assert g is not None and g.tripped
    assert rx.store.age("MotReq_Velocity", 8e-3) is None  # absent: the supervisor holds
    assert g.guard.rejected["sources"] + g.guard.rejected["repeat"] >= 3
    assert "tripped" in g.guard.log[-1]
    gp = GuardParams()
    for k in range(8, 8 + gp.window + gp.clear_periods + 1):  # a clean window clears it
        rx.on_frame(_req(k), k * 1e-3)
        rx.end_period()
    assert not g.tripped and "cleared" in g.guard.log[-1]


def test_own_ids_from_the_bus_are_impersonation():
    rx = _rx()
    fid = CODEC.message("CTRL_ValveCmd").frame_id
    msg = can.Message(arbitration_id=fid, is_fd=True,
                      data=bytes(CODEC.message("CTRL_ValveCmd").length))
    assert rx.on_frame(msg, 0.0) is None
    assert rx.drops["impersonation"] == 1 and rx.guard is not None
    assert rx.guard.impersonations == 1


@pytest.mark.parametrize("allow", [False, True])
def test_bunched_frames_of_one_sender(allow: bool):
    """A late frame and the next one on time in the same period: one source when bunching
    is allowed (real time), two otherwise (lockstep, where periods are exact)."""
    rx = _rx(allow_bunching=allow)
    rx.on_frame(_req(0), 0.0)
    rx.end_period()
    rx.on_frame(_req(1, v=0.01), 1e-3)
    rx.on_frame(_req(2, v=0.02), 1.5e-3)
    rx.end_period()
    g = rx.guard
    assert g is not None
    if allow:
        assert g.guard.rejected["sources"] == 0
        assert rx.store.get("MotReq_Velocity", 2e-3, 1.0) == pytest.approx(0.02)
    else:
        assert g.guard.rejected["sources"] == 2
        assert rx.store.get("MotReq_Velocity", 2e-3, 1.0) == pytest.approx(0.05)


def test_other_frames_are_stored_at_once():
    rx = _rx()
    name = "SENS_Pressures"
    sig = {s.name: 0 for s in CODEC.message(name).signals
           if not s.name.endswith(("_Crc", "_Counter"))}
    sig.update({"Press_Pist": 20e5, "Press_Rod": 10e5, "Press_A": 20e5, "Press_B": 3e5,
                "Press_Acc": 3e5})
    data = E2E_.protect(name, sig, 0)
    rx.on_frame(can.Message(arbitration_id=CODEC.message(name).frame_id, is_fd=True,
                            data=data), 0.0)
    assert rx.store.get("Press_Pist", 0.0, 1.0) == pytest.approx(20e5, abs=1e3)


def test_without_a_guard_end_period_does_nothing():
    rx = Receiver(CODEC)
    assert rx.on_frame(_req(0), 0.0) == MOTION_REQ
    rx.end_period()
    assert rx.store.get("MotReq_Velocity", 0.0, 1.0) == pytest.approx(0.05)
