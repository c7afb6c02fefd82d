"""The real-time loop's own costs (eha_ctrl.period_sync): the garbage collector runs only
right after a step and is left as it was; reaction samples are split by the kind of step.

A scripted bus and a clock that moves only when the loop waits stand in for the bus and
the wall clock (as in tests/daemon/test_period_sync.py).
"""

from __future__ import annotations

import gc
from collections.abc import Callable

import can
import numpy as np

from eha_ctrl.io.codec import Codec
from eha_ctrl.loop import BusIO, ControlLoop
from eha_ctrl.params import load_params
from eha_ctrl.period_sync import collect_after_step
from eha_ctrl.stepper import ControllerStep
from eha_ctrl.types import Command, Request, Sensors, Status
from firmware_model import slots as L
from firmware_model.nodes import RigNodes

PERIOD = 1e-3
CODEC = Codec()
SYNC_ID = CODEC.message("HOST_Sync").frame_id


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class ScriptedBus:
    """Answers each HOST_Sync with the rig nodes' four frames 100 µs later, except in the
    periods ``silent`` names."""

    def __init__(self, clock: Clock, silent: Callable[[int], bool]) -> None:
        self.clock = clock
        self.silent = silent
        self.due: list[tuple[float, can.Message]] = []
        self.nodes = RigNodes(None, rig_state_every=10**9)
        self.k = 0
        m = np.zeros(L.NM)
        m[[L.M_P_PIST, L.M_P_ROD, L.M_P_A, L.M_P_B, L.M_P_ACC]] = (30e5, 20e5, 30e5, 6e5, 6e5)
        m[L.M_X] = 0.1
        m[L.M_INV_STATE] = 1.0
        self.meas = m

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id != SYNC_ID:
            return
        self.k += 1
        frames = self.nodes.frames(self.meas, 0.0)  # every period: the counters go on
        if not self.silent(self.k):
            self.due += [(self.clock.t + 100e-6, f) for f in frames]

    def recv(self, timeout: float | None = None) -> can.Message | None:
        end = self.clock.t + (timeout or 0.0)
        self.due.sort(key=lambda x: x[0])
        if self.due and self.due[0][0] <= end:
            t, msg = self.due.pop(0)
            self.clock.t = max(self.clock.t, t)
            return msg
        self.clock.t = end
        return None


def _loop(silent: Callable[[int], bool], seen: list[tuple[bool, int]]) -> ControlLoop:
    clock = Clock()
    io = BusIO(ScriptedBus(clock, silent), CODEC)  # type: ignore[arg-type]
    ctrl = ControllerStep(load_params())

    def step(s: Sensors, r: Request, t: float) -> tuple[Command, Status]:
        seen.append((gc.isenabled(), gc.get_freeze_count()))
        clock.t += 50e-6  # the step takes 50 µs
        return ctrl(s, r, t)

    return ControlLoop(io, step, period=PERIOD, clock=clock, period_sync=0.6,
                       keep_step_times=True)


def test_the_collector_waits_for_the_step_and_is_left_as_it_was() -> None:
    seen: list[tuple[bool, int]] = []
    loop = _loop(lambda k: False, seen)
    enabled, frozen = gc.isenabled(), gc.get_freeze_count()
    try:
        loop.run_realtime(duration=30 * PERIOD)
        assert len(seen) >= 29
        # off while the loop runs (it collects after each step), the start-up objects frozen
        assert all(not on and n > 0 for on, n in seen)
        assert (gc.isenabled(), gc.get_freeze_count()) == (enabled, frozen)
        gc.disable()
        loop.run_realtime(duration=5 * PERIOD)  # a collector off before stays off
        assert not gc.isenabled()
    finally:
        if enabled:
            gc.enable()


def test_collect_after_step_collects_past_the_threshold_only() -> None:
    enabled = gc.isenabled()
    gc.disable()
    try:
        gc.collect()
        t0 = gc.get_threshold()[0]
        keep = [[] for _ in range(t0 // 2)]
        collect_after_step()
        assert gc.get_count()[0] >= len(keep)  # below the threshold: nothing collected
        keep += [[] for _ in range(t0)]
        collect_after_step()
        assert gc.get_count()[0] < t0 // 2  # past it: generation 0 collected
    finally:
        if enabled:
            gc.enable()


def test_reaction_samples_split_by_the_kind_of_step() -> None:
    seen: list[tuple[bool, int]] = []
    loop = _loop(lambda k: k in (10, 11), seen)  # the rig is silent in periods 10 and 11
    loop.run_realtime(duration=30 * PERIOD)
    inputs = loop.stats.inputs
    assert inputs is not None
    # 10 and 11 silent, and 12's frames dropped: their alive counters jumped two periods
    assert inputs.at_deadline == 3 and len(inputs.reaction_at_deadline_s) == 3
    assert len(inputs.reaction_on_set_s) == inputs.complete
    assert (len(inputs.reaction_on_set_s) + len(inputs.reaction_at_deadline_s)
            == len(loop.stats.reaction_s))
    # on the complete set: the last frame came with the pressures, the step took 50 µs
    assert np.allclose(inputs.reaction_on_set_s, 50e-6, atol=1e-9)
    # at the deadline: the last pressure frame is a period or two old by then
    assert min(inputs.reaction_at_deadline_s) > PERIOD
    summary = loop.stats.summary()
    assert summary["reaction_on_set_p99_us"] == np.float64(
        np.percentile(1e6 * np.asarray(inputs.reaction_on_set_s), 99))
    assert summary["reaction_at_deadline_p50_us"] > 1e3
    assert summary["overruns_late_step"] + summary["overruns_skipped_tick"] == summary["overruns"]
