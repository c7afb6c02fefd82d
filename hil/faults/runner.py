"""One fault scenario: host, controller and rig exchanging the real DBC frames by direct calls.

The order of one period k (t = k * period) is the lockstep order of
:func:`hil.harness.direct.run_direct`: the host sends its request, the rig force set-point and
SYNC; the rig advances the plant with the commands of the previous period and publishes
its frames (through the injector); a spoofing node, if any, sends its frames; the
controller reads what arrived, steps and sends its commands, which the drives take for
the next period. Unlike ``ControlLoop.on_message_lockstep`` the controller steps at every
period end whatever arrived (as it does at its deadline in real time), so a missing
frame shows as a stale stream, not as a stalled loop.

Measured per period: true rod position and pressures, the controller's status, the
commands the drives applied, and an *oracle* of what the controller's inputs show
(:func:`cause_visible`), computed here independently of the supervisor.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import can
import numpy as np

from eha_ctrl.controller import Controller
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2EReceiver, Verdict
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.types import Request, Sensors
from firmware_model import slots as L
from firmware_model.faults import GuardedRigNodes, GuardParams, Injection
from hil.faults.guard import GuardedBusIO
from hil.plant import Plant
from hil.plant.params import RigParams, load_rig


class Spoofer(Protocol):
    """A second node: sees every frame on the bus, puts its own frames on it."""

    def observe(self, msg: can.Message, k: int) -> None: ...

    def __call__(self, k: int, t: float) -> list[can.Message]: ...


class _Host:
    """The host's frames; a payload already encoded is only resealed with the next counter."""

    def __init__(self, codec: Codec, out: _Capture) -> None:
        self.tx = Transmitter(out, codec)
        self.out = out
        self._cache: dict[tuple[str, tuple[tuple[str, float], ...]], can.Message] = {}
        self._ctr: dict[str, int] = {}

    def send(self, name: str, signals: dict[str, float]) -> None:
        key = (name, tuple(signals.items()))
        tmpl = self._cache.get(key)
        if tmpl is None:
            tmpl = self._cache[key] = self.tx.frame(name, signals)
        fid = tmpl.arbitration_id
        data = bytes(tmpl.data)
        if self.tx.e2e.is_protected(fid):
            c = self._ctr[name] = (self._ctr.get(name, -1) + 1) % 16
            data = self.tx.e2e.seal(fid, data, c)
        self.out.send(can.Message(arbitration_id=fid, is_extended_id=tmpl.is_extended_id,
                                  is_fd=tmpl.is_fd, bitrate_switch=tmpl.bitrate_switch,
                                  data=data))


class _Capture:
    """A ``send`` target that keeps the frames of the period."""

    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.frames.append(msg)


@dataclass(frozen=True)
class Scenario:
    """A fault case: load, motion, injections and when the host resets.

    Times [s] are simulated time. The host requests ``v_move`` from ``t_move`` on and holds
    ``force`` [N] on the rod throughout (``force_profile`` overrides it); ``reset_at``..
    ``reset_at + 0.05`` it sends ResetHold. ``kill`` = (t_stop, t_restart): the controller
    sends nothing in between and restarts from its initial state.
    """

    name: str
    injections: tuple[Injection, ...] = ()
    force: float = -45e3
    force_profile: Callable[[float], float] | None = None
    x0: float = 0.15
    p_acc0: float = 3.0e5  # [Pa abs]
    v_move: float = 0.02
    t_move: float = 0.3
    onset: float = 0.8
    reset_at: float = 6.3
    duration: float = 7.0
    kill: tuple[float, float] | None = None
    spoofer: Spoofer | None = None
    v_after: float | None = None  # request after the reset [m/s] (None: v_move)
    refill_at: float = math.inf  # [s] service: the low-pressure circuit topped up to its start
    expect_hold: bool = True
    motor_budget: int = 1  # [periods] detect -> motor stopped (more if the inverter is cut off)
    gap: str = ""  # a cause the controller does not handle yet (documented, see tests)
    drift_after_cause: bool = False  # the cause moves the load itself: drift from its end


@dataclass
class Trace:
    t: np.ndarray
    x: np.ndarray  # true rod position [m]
    p_max: np.ndarray  # max true pressure of p_pist, p_rod, p_A, p_B [Pa abs]
    p_acc: np.ndarray  # true accumulator pressure [Pa abs]
    hold: np.ndarray  # controller status HOLD (bool; False while killed)
    faults: np.ndarray  # status fault bits
    safe_cmd: np.ndarray  # the valve driver applies the safe state (LH 0 A, Diff off)
    motor_cmd: np.ndarray  # speed request the inverter applies [rad/s]
    visible: np.ndarray  # oracle: a cause is visible in the controller's inputs
    inv_state: np.ndarray  # measured inverter state
    i_lh: np.ndarray  # measured LH coil currents, the larger of the two [A]
    events: list[str] = field(default_factory=list)
    drops_ctrl: dict[str, int] = field(default_factory=dict)
    drops_rig: dict[str, int] = field(default_factory=dict)
    guard_ctrl: dict[str, int] = field(default_factory=dict)
    guard_rig: dict[str, int] = field(default_factory=dict)
    guard_log: list[str] = field(default_factory=list)
    applied: list[can.Message] = field(default_factory=list)
    spoofed: list[can.Message] = field(default_factory=list)
    base_accepted: int = 0  # spoofed frames a plain E2E receiver would have accepted
    injected: dict[str, int] = field(default_factory=dict)


class CauseOracle:
    """What a complete supervisor would see in the controller's inputs (debounced as the
    supervisor's parameters say): stale or absent streams, non-finite values, a drive in
    timeout or fault, valve-driver fault bits, pressures and accumulator out of their limits,
    a frozen pressure stream (sensor noise makes bit-identical samples improbable), and a
    port pressure that contradicts an LH valve commanded open."""

    def __init__(self, params: ControllerParams) -> None:
        self.sp = params.supervisor
        self.open_current = params.actuator.lh_current_full * 0.9
        self.t_over = self.t_lo = self.t_hi = 0.0
        self.t_impl = 0.0
        self.t_open = [0.0, 0.0]
        self.hist: deque[tuple[float, float, float]] = deque(maxlen=21)
        self._last: deque[tuple[float, ...]] = deque(
            maxlen=int(round(self.sp.frozen_time / params.period)) + 2)

    def step(self, s: Sensors, valve_fault: bool, i_lhp: float, i_lhr: float,
             dt: float) -> bool:
        sp = self.sp
        vis = (s.age_pressure > sp.age_pressure or s.age_position > sp.age_position
               or s.age_drive > sp.age_drive or s.age_valves > sp.age_valves)
        ps = (s.p_pist, s.p_rod, s.p_a, s.p_b, s.p_acc)
        if not all(math.isfinite(p) for p in (*ps, s.x)):
            return True
        vis = vis or s.inverter_state in (2, 3) or valve_fault
        self.t_over = self.t_over + dt if max(ps[:4]) > sp.p_max else 0.0
        self.t_lo = self.t_lo + dt if s.p_acc < sp.p_acc_min else 0.0
        self.t_hi = self.t_hi + dt if s.p_acc > sp.p_acc_max else 0.0
        vis = vis or self.t_over > sp.p_max_time or self.t_lo > sp.p_acc_time
        vis = vis or self.t_hi > sp.p_acc_time
        self._last.append(ps)
        if len(self._last) == self._last.maxlen and len(set(self._last)) == 1:
            vis = True
        # an open LH valve joins chamber and port: they cannot differ by tens of bar
        for j, i in enumerate((i_lhp, i_lhr)):
            self.t_open[j] = self.t_open[j] + dt if i >= self.open_current else 0.0
        # ... and a chamber that fills is fed from its port: the port cannot be far below it
        # (expanding while its pressure does not fall, as it does in decompression)
        self.hist.append((s.x, s.p_pist, s.p_rod))
        span = dt * (len(self.hist) - 1)  # means over 20 ms
        v, pdp, pdr = ((a - b) / span for a, b in zip(self.hist[-1], self.hist[0], strict=True)) \
            if span > 0 else (0.0, 0.0, 0.0)
        dpp, dpr = s.p_pist - s.p_a, s.p_rod - s.p_b
        bad = ((self.t_open[0] > sp.lh_open_time and abs(dpp) > sp.dp_open_max)
               or (self.t_open[1] > sp.lh_open_time and abs(dpr) > sp.dp_open_max)
               or (v > sp.v_fill and pdp > -sp.dp_fall and dpp > sp.dp_open_max)
               or (v < -sp.v_fill and pdr > -sp.dp_fall and dpr > sp.dp_open_max))
        self.t_impl = self.t_impl + dt if bad else 0.0
        return vis or self.t_impl > sp.dp_open_time


class _Run:
    """One scenario's rig nodes, controller, host and trace, advanced one period at a time
    in the order of the module docstring."""

    def __init__(self, sc: Scenario, params: ControllerParams, rig: RigParams,
                 guard: GuardParams | None, seed: int, controller: Controller | None) -> None:
        self.sc = sc
        self.dt = dt = params.period
        self.codec = codec = Codec()
        f0 = sc.force_profile(0.0) if sc.force_profile else sc.force
        self.plant = Plant(rig, period=dt, x0=sc.x0, force0=f0, p_acc0=sc.p_acc0, seed=seed)
        self.y_lp0 = self.plant.y[[L.OIL_A, L.OIL_B, L.OIL_LP]].copy()
        self.ctrl_out, self.host_out = _Capture(), _Capture()
        self.nodes = GuardedRigNodes(_Capture(), sc.injections, guard, codec=codec, force0=f0)
        self.io = GuardedBusIO(self.ctrl_out, codec, guard)  # type: ignore[arg-type]
        self.host = _Host(codec, self.host_out)
        self.ctl = controller if controller is not None else Controller(params)
        self.state = self.ctl.initial_state()
        self.oracle = CauseOracle(params)
        self.req_id = codec.message("HOST_MotionReq").frame_id
        self.n = n = int(round(sc.duration / dt))
        self.tr = Trace(t=dt * np.arange(n), x=np.zeros(n), p_max=np.zeros(n),
                        p_acc=np.zeros(n), hold=np.zeros(n, bool), faults=np.zeros(n, np.int64),
                        safe_cmd=np.zeros(n, bool), motor_cmd=np.zeros(n),
                        visible=np.zeros(n, bool), inv_state=np.zeros(n), i_lh=np.zeros(n))
        self.shadow = E2EReceiver(self.nodes.e2e)  # what the base receiver would have done
        self.cmd_ids = {codec.message(m).frame_id for m in ("CTRL_InverterCmd", "CTRL_ValveCmd",
                                                             "HOST_MotionReq")}
        self.spoof_ids: set[int] = set()
        self.t = 0.0

    def _count_spoof(self, f: can.Message) -> None:
        ok = self.shadow.accept(f.arbitration_id, f.data) == Verdict.OK
        if ok and id(f) in self.spoof_ids:
            self.tr.base_accepted += 1

    def to_rig(self, f: can.Message) -> None:
        if f.arbitration_id in self.cmd_ids:
            self._count_spoof(f)
        self.nodes.on_frame(f)

    def to_ctrl(self, f: can.Message) -> None:
        if f.arbitration_id == self.req_id:
            self._count_spoof(f)
        self.io.feed(f, self.t)

    def _host_period(self, k: int) -> None:
        """The host's request, force set-point and SYNC, delivered."""
        sc, t, dt = self.sc, self.t, self.dt
        force = sc.force_profile(t) if sc.force_profile else sc.force
        v = sc.v_move if t >= sc.t_move else 0.0
        if t >= sc.reset_at and sc.v_after is not None:
            v = sc.v_after
        if abs(t - sc.refill_at) < 0.5 * dt:
            self.plant.y[[L.OIL_A, L.OIL_B, L.OIL_LP]] = self.y_lp0
        reset = sc.reset_at <= t < sc.reset_at + 0.05
        self.host.send(MOTION_REQ, motion_request_signals(Request(v=v, reset=reset)))
        self.host.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": force})
        self.host.send("HOST_Sync", {"Sync_Counter": k})
        for m in self.host_out.frames:
            if sc.spoofer is not None:
                sc.spoofer.observe(m, k)
            if m.arbitration_id == self.req_id:
                self.to_ctrl(m)
            else:
                self.to_rig(m)
        self.host_out.frames.clear()

    def _rig_period(self, k: int) -> None:
        """The SYNC advanced the plant: drives apply last period's commands; the rig's
        frames and then the spoofer's go out; the true state is traced."""
        tr, plant, sc, t = self.tr, self.plant, self.sc, self.t
        cmd = self.nodes.command()
        tr.safe_cmd[k] = (cmd[L.C_I_LHP] == 0.0 and cmd[L.C_I_LHR] == 0.0
                          and cmd[L.C_DIFF_PIST] == 0.0 and cmd[L.C_DIFF_ROD] == 0.0)
        tr.motor_cmd[k] = cmd[L.C_SPEED]
        meas = plant.step(cmd)
        for f in self.nodes.frames(meas, plant.time):
            self.io.feed(f, t)
        if sc.spoofer is not None:
            for f in sc.spoofer(k, t):
                tr.spoofed.append(f)
                self.spoof_ids.add(id(f))
                self.to_ctrl(f)
                if f.arbitration_id != self.req_id:
                    self.to_rig(f)
        tr.x[k] = plant.y[L.X]
        tr.p_max[k] = max(plant.alg[L.A_P_PIST], plant.alg[L.A_P_ROD], plant.alg[L.A_P_A],
                          plant.alg[L.A_P_B])
        tr.p_acc[k] = plant.alg[L.A_P_LP]
        tr.inv_state[k] = meas[L.M_INV_STATE]
        tr.i_lh[k] = max(meas[L.M_I_LHP], meas[L.M_I_LHR])

    def _controller_period(self, k: int) -> None:
        """The controller reads what arrived and, unless killed, steps and sends."""
        sc, t, tr, io = self.sc, self.t, self.tr, self.io
        killed = sc.kill is not None and sc.kill[0] <= t < sc.kill[1]
        if sc.kill is not None and abs(t - sc.kill[1]) < 0.5 * self.dt:
            self.state = self.ctl.initial_state()  # a restarted daemon
        io.end_period()
        s = io.sensors(t)
        vf = io.valves.feedback(t)
        tr.visible[k] = self.oracle.step(s, vf.fault, float(self.nodes.cmd[L.C_I_LHP]),
                                         float(self.nodes.cmd[L.C_I_LHR]), self.dt)
        tr.visible[k] |= io.guard.tripped or self.nodes.guard.tripped
        if killed:
            return
        self.state, c, status, ev = self.ctl.step(self.state, s, io.request(t))
        tr.events.extend(f"{e.t:.3f} {e.kind}: {e.detail}" for e in ev)
        tr.hold[k] = status.hold
        tr.faults[k] = status.faults
        io.send_command(c)
        for f in self.ctrl_out.frames:
            if sc.spoofer is not None:
                sc.spoofer.observe(f, k)
            self.to_rig(f)
        self.ctrl_out.frames.clear()

    def period(self, k: int) -> None:
        self.t = k * self.dt
        self.nodes.t = self.t
        self._host_period(k)
        self._rig_period(k)
        self._controller_period(k)

    def trace(self) -> Trace:
        """The trace, with the nodes' and guards' counters and logs."""
        tr, io, nodes = self.tr, self.io, self.nodes
        tr.drops_ctrl = dict(io.rx.drops)
        tr.drops_rig = dict(nodes.drops)
        tr.guard_ctrl = dict(io.guard.rejected)
        tr.guard_rig = dict(nodes.guard.rejected)
        tr.guard_log = io.guard.log + nodes.guard.log
        tr.applied = nodes.applied + io.applied
        tr.injected = dict(nodes.injected)
        return tr


def run_scenario(sc: Scenario, *, params: ControllerParams | None = None,
                 rig: RigParams | None = None, guard: GuardParams | None = None,
                 seed: int = 0, controller: Controller | None = None) -> Trace:
    """Run one scenario (see module doc); deterministic for a given seed.

    ``controller``: the controller under test (default: ``Controller(params)``)."""
    run = _Run(sc, params if params is not None else load_params(),
               rig if rig is not None else load_rig(), guard, seed, controller)
    for k in range(run.n):
        run.period(k)
    return run.trace()
