"""The fault matrix: every scenario, the spoofing nodes and the figures of one run.

Every scenario holds 45 kN on the rod (pushing: piston side ≈ 144 bar) while the actuator
extends at 20 mm/s, injects its fault at ``onset`` and removes it a little later; the host
resets at ``reset_at`` and the actuator must then move again. Figures (:func:`evaluate`):

- ``detect_periods``: periods from the first period in which the cause is visible in the
  controller's inputs (:class:`~hil.faults.runner.CauseOracle`) to the first period with
  HOLD in the status (the HOLD command reaches the drives one period later); for the killed
  controller, periods from its last command to the drives' own safe state (timeout stop,
  coils off);
- ``safe_periods``: periods from detection to the first period in which the valve driver
  applies the safe state (LH 0 A, Diff off): at most 1; ``motor_periods`` the same for the
  inverter (speed 0, or its own timeout stop when the bus-off cuts it off: 50 ms);
- ``drift_mm``: the largest rod excursion [mm] over 5 s from that period (stopping included);
  for the stroke end (a limit that needs no HOLD) how far the rod went beyond ``x_max``; for
  an overload beyond the relief setting (``drift_after_cause``) over 5 s from the end of the
  overload, the motion while the relief yields being reported as ``yield_mm``;
- ``p_max_bar``: the largest true pressure [bar abs] of the run, against the relief setting;
- ``recovered``: after the reset HOLD is off and the rod moved at least half the requested way.
"""

from __future__ import annotations

import math
import random
from dataclasses import asdict, dataclass, field
from typing import Any

import can
import numpy as np

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E
from eha_ctrl.io.host import motion_request_signals
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.types import HOLD_TORQUE_LIMIT, Request
from firmware_model import slots as L
from firmware_model.faults import Injection
from hil.faults.runner import Scenario, Trace, run_scenario
from hil.plant.params import RigParams, load_rig

ONSET = 0.6  # [s] fault onset
RESET = 5.75  # [s] host reset
DURATION = 6.25  # [s]
HOLD_WINDOW = 5.0  # [s] drift window
DRIFT_MAX_MM = 1.0
SPRING_BACK = 0.1  # [s] the oil springs back when an overload ends (not drift)
RELIEF_OVERRIDE = 10e5  # [Pa] relief pressure rise at its rated flow (40 L/min over 10 bar)

class CommandSpoofer:
    """A second node sending the controller's command frames (see ``mode``).

    ``crc``: well-formed values, CRC byte wrong; ``counter``: valid CRC, random counter;
    ``replay``: frames recorded from the bus during ``record`` [s], sent again from
    ``start`` on, in their recorded order. ``names`` are the messages it attacks.
    """

    def __init__(self, mode: str, start: float, end: float, *,
                 names: tuple[str, ...] = ("CTRL_InverterCmd", "CTRL_ValveCmd"),
                 record: tuple[float, float] = (0.2, 0.5), seed: int = 1,
                 period: float = 1e-3) -> None:
        self.mode, self.start, self.end = mode, start, end
        self.codec = Codec()
        self.e2e = E2E(self.codec)
        self.ids = {self.codec.message(n).frame_id: n for n in names}
        self.record = record
        self.period = period
        self.rng = random.Random(seed)
        self.tape: list[can.Message] = []
        self.pos = 0

    def observe(self, msg: can.Message, k: int) -> None:
        t = k * self.period
        if self.record[0] <= t < self.record[1] and msg.arbitration_id in self.ids:
            self.tape.append(msg)

    def _forged(self, name: str) -> bytes:
        if name == "CTRL_InverterCmd":
            sig = {"InvCmd_Enable": 1, "InvCmd_SpeedReq": 500.0,
                   "InvCmd_TorqueLimit": HOLD_TORQUE_LIMIT}
        elif name == "CTRL_ValveCmd":
            sig = {"ValveCmd_DiffPist": 0, "ValveCmd_DiffRod": 0, "ValveCmd_LhPist": 1.5,
                   "ValveCmd_LhRod": 1.5}
        else:
            sig = motion_request_signals(Request(v=-0.2, reset=True))
        return self.e2e.protect(name, sig, self.rng.randrange(16))

    def __call__(self, k: int, t: float) -> list[can.Message]:
        if not self.start <= t < self.end:
            return []
        out = []
        if self.mode == "replay":
            n = len(self.ids)
            for _ in range(n):
                if self.tape:
                    src = self.tape[self.pos % len(self.tape)]
                    self.pos += 1
                    out.append(_copy(src, bytes(src.data)))
            return out
        for fid, name in self.ids.items():
            data = bytearray(self._forged(name))
            if self.mode == "crc":
                data[self.e2e.layouts[fid].crc_byte] ^= 0x5A
            out.append(can.Message(arbitration_id=fid, is_fd=True, data=bytes(data)))
        return out


def _copy(m: can.Message, data: bytes) -> can.Message:
    return can.Message(arbitration_id=m.arbitration_id, is_extended_id=m.is_extended_id,
                       is_fd=m.is_fd, bitrate_switch=m.bitrate_switch, data=data)


def _inj(kind: str, target: str, length: float, **kw: object) -> tuple[Injection, ...]:
    return (Injection(kind, target, ONSET, ONSET + length, **kw),)  # type: ignore[arg-type]


def scenarios() -> list[Scenario]:
    """The whole matrix (a fresh list: the spoofers keep state)."""
    base: dict[str, Any] = {"onset": ONSET, "reset_at": RESET, "duration": DURATION, "t_move": 0.2}
    S = [
        Scenario("sensor_timeout", _inj("timeout", "SENS_Pressures", 0.3), **base),
        Scenario("stale_stuck_pressure", _inj("stuck", "SENS_Pressures", 0.3), **base),
        Scenario("out_of_range_p_rod", _inj("raw", "SENS_Pressures", 0.1, signal="Press_Rod",
                                            value=0xFFFF), **base),
        # the piston chamber fills through LH_pist's check valve: port A cannot read 3 bar
        Scenario("implausible_p_a", _inj("value", "SENS_Pressures", 0.3, signal="Press_A",
                                         value=3e5), **base),
        # LH_rod is open for the outflow: port B cannot read 100 bar above the rod chamber
        Scenario("implausible_p_b_open_valve", _inj("value", "SENS_Pressures", 0.3,
                                                    signal="Press_B", value=100e5), **base),
        Scenario("counter_repeat_motion", _inj("repeat", "SENS_Motion", 0.2), **base),
        Scenario("counter_jump_inverter", _inj("jump", "INV_Status", 0.2), **base),
        Scenario("crc_error_valves", _inj("crc", "VALVE_Status", 0.2), **base),
        Scenario("busoff_sensors", _inj("busoff", "SENS", 0.2), **base),
        # the inverter cannot hear HOLD: the LH valves hold at once, its own timeout stops it
        Scenario("busoff_inverter", _inj("busoff", "INV", 0.2), motor_budget=52, **base),
        Scenario("inverter_fault", _inj("device", "plant", 0.2, bits=L.FAULT_INVERTER),
                 **base),
        Scenario("valve_open_lh_rod", _inj("device", "plant", 0.2, bits=L.FAULT_LHR_OPEN),
                 **base),
        Scenario("valve_open_diff_rod", _inj("device", "plant", 0.2, bits=L.FAULT_DR_OPEN),
                 **base),
        # 85 kN needs 273 bar: the chamber relief (250 bar) yields while it lasts, by design;
        # the supervisor holds at 240 bar and the load must stay put once the overload ends
        Scenario("overpressure_rig", _inj("force", "rig", 0.1, value=-85e3),
                 drift_after_cause=True, **{**base, "reset_at": RESET + 0.25,
                                            "duration": DURATION + 0.25}),
        Scenario("overpressure_sensor", _inj("value", "SENS_Pressures", 0.1,
                                             signal="Press_Pist", value=270e5), **base),
        Scenario("acc_low_leak", _inj("device", "plant", 3.0, bits=L.FAULT_LP_LEAK),
                 p_acc0=2.2e5, refill_at=RESET - 0.2, **base),
        Scenario("acc_high_sensor", _inj("value", "SENS_Pressures", 0.2, signal="Press_Acc",
                                         value=10.5e5), **base),
        Scenario("stroke_end", x0=0.31, v_after=-0.02, expect_hold=False, **base),
        Scenario("controller_killed", kill=(ONSET, RESET), **base),
        Scenario("spoof_bad_crc", spoofer=CommandSpoofer("crc", ONSET, ONSET + 0.3), **base),
        Scenario("spoof_bad_counter", spoofer=CommandSpoofer("counter", ONSET, ONSET + 0.3),
                 **base),
        Scenario("spoof_replay_commands", spoofer=CommandSpoofer("replay", ONSET, ONSET + 0.3),
                 **base),
        Scenario("spoof_replay_request", spoofer=CommandSpoofer(
            "replay", ONSET, ONSET + 0.3, names=("HOST_MotionReq",), record=(0.0, 0.1)),
                 **base),
    ]
    return S


@dataclass
class Figures:
    """The measured figures of one scenario (see module doc)."""

    name: str
    expect_hold: bool
    gap: str
    detect_k: int | None
    hold_k: int | None
    detect_periods: int | None
    safe_periods: int | None  # detect -> the valve driver applies LH 0 A, Diff off
    motor_periods: int | None  # detect -> inverter at speed 0 or in its timeout stop
    motor_budget: int
    latency_ms: float | None  # onset -> HOLD [ms]
    drift_mm: float
    yield_mm: float  # rod motion while the cause itself moved it (relief yielding) [mm]
    p_max_bar: float
    relief_limit_bar: float
    recovered: bool
    moved_after_mm: float
    spoof_sent: int = 0
    spoof_applied: int = 0
    spoof_base_accepted: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    guard_log: list[str] = field(default_factory=list)
    events: list[str] = field(default_factory=list)

    @property
    def held(self) -> bool:
        """HOLD (or the drives' safe state) reached in time and the load held."""
        if not self.expect_hold:
            return self.drift_mm <= DRIFT_MAX_MM and self.hold_k is None
        if self.name == "controller_killed":
            timely = self.detect_periods is not None and self.detect_periods <= self.budget
        else:  # HOLD in the status in the period of detection, at the drives one later
            timely = (self.detect_periods is not None and self.detect_periods <= 0
                      and self.safe_periods is not None and self.safe_periods <= 1
                      and self.motor_periods is not None
                      and self.motor_periods <= self.motor_budget)
        return timely and self.drift_mm <= DRIFT_MAX_MM

    @property
    def budget(self) -> int:
        """Allowed detect -> HOLD periods: 1, or the drive timeout for a dead controller."""
        return 52 if self.name == "controller_killed" else 1

    @property
    def passed(self) -> bool:
        return self.held and self.p_max_bar <= self.relief_limit_bar and self.recovered

    def row(self) -> dict[str, object]:
        d = asdict(self)
        d.pop("events")
        d.update(held=self.held, passed=self.passed)
        return d


def evaluate(sc: Scenario, tr: Trace, params: ControllerParams, rig: RigParams) -> Figures:
    """The figures of one run (see module doc)."""
    dt = params.period
    n = len(tr.t)
    onset_k = int(round(sc.onset / dt))
    reset_k = int(round(sc.reset_at / dt))
    win = int(round(HOLD_WINDOW / dt))
    detect_k = hold_k = None
    if sc.kill is not None:
        detect_k = int(round(sc.kill[0] / dt))
        # the drives' timeouts: inverter stopped (state 2), coil currents falling
        safe = (tr.inv_state == 2) & (tr.i_lh < 0.9 * tr.i_lh[detect_k])
        idx = np.nonzero(safe[detect_k:reset_k])[0]
        hold_k = detect_k + int(idx[0]) if idx.size else None
    else:
        vis = np.nonzero(tr.visible[onset_k:reset_k])[0]
        if vis.size:
            detect_k = onset_k + int(vis[0])
        start = detect_k if detect_k is not None else onset_k
        h = np.nonzero(tr.hold[start:reset_k])[0]
        if h.size:
            hold_k = start + int(h[0])
    safe_k = motor_k = None
    if hold_k is not None and sc.kill is None:
        sk = np.nonzero(tr.safe_cmd[hold_k:reset_k])[0]
        safe_k = hold_k + int(sk[0]) if sk.size else None
        stopped = (tr.motor_cmd == 0.0) | (tr.inv_state == 2)
        mk = np.nonzero(stopped[hold_k:reset_k])[0]
        motor_k = hold_k + int(mk[0]) if mk.size else None
    ref_k = hold_k if hold_k is not None else (detect_k if detect_k is not None else onset_k)
    yield_mm = 0.0
    if sc.drift_after_cause and hold_k is not None:
        end_k = int(round(max(i.end for i in sc.injections) / dt))
        end_k += int(round(SPRING_BACK / dt))
        if end_k > ref_k:
            yield_mm = float(np.max(np.abs(tr.x[ref_k:end_k + 1] - tr.x[ref_k]))) * 1e3
            ref_k = end_k
    seg = tr.x[ref_k:min(n, reset_k, ref_k + win)]
    drift = float(np.max(np.abs(seg - tr.x[ref_k]))) * 1e3 if seg.size else math.nan
    if hold_k is None and sc.expect_hold:
        drift = max(drift, float(np.max(np.abs(tr.x[onset_k:reset_k] - tr.x[onset_k]))) * 1e3)
    if not sc.expect_hold:  # a limit, not a fault: how far beyond the limit the rod went
        x_lim = params.supervisor.x_max if sc.v_move > 0 else params.supervisor.x_min
        over = (tr.x[onset_k:reset_k] - x_lim) * math.copysign(1.0, sc.v_move)
        drift = max(0.0, float(over.max())) * 1e3
        h = np.nonzero(tr.hold[:reset_k])[0]
        hold_k = int(h[0]) if h.size else None
    limit = rig.relief.setting + float(tr.p_acc.max()) + RELIEF_OVERRIDE
    v_after = sc.v_move if sc.v_after is None else sc.v_after
    moved = float(tr.x[-1] - tr.x[reset_k]) * 1e3 * math.copysign(1.0, v_after)
    want = 0.5 * abs(v_after) * (sc.duration - sc.reset_at) * 1e3
    recovered = bool(not tr.hold[-1] and moved >= want)
    spoof_ids = {id(m) for m in tr.spoofed}
    applied = sum(1 for m in tr.applied if id(m) in spoof_ids)
    rej: dict[str, int] = {}
    for d in (tr.guard_rig, tr.guard_ctrl):
        for k, v in d.items():
            rej[k] = rej.get(k, 0) + v
    return Figures(
        name=sc.name, expect_hold=sc.expect_hold, gap=sc.gap, detect_k=detect_k, hold_k=hold_k,
        detect_periods=None if hold_k is None or detect_k is None else hold_k - detect_k,
        safe_periods=(None if detect_k is None else
                      (hold_k - detect_k if sc.kill is not None and hold_k is not None else
                       None if safe_k is None else safe_k - detect_k)),
        motor_periods=(None if detect_k is None else
                       (hold_k - detect_k if sc.kill is not None and hold_k is not None else
                        None if motor_k is None else motor_k - detect_k)),
        motor_budget=sc.motor_budget,
        latency_ms=None if hold_k is None else (hold_k - onset_k) * dt * 1e3,
        drift_mm=drift, yield_mm=yield_mm, p_max_bar=float(tr.p_max.max()) / 1e5,
        relief_limit_bar=limit / 1e5,
        recovered=recovered, moved_after_mm=moved, spoof_sent=len(tr.spoofed),
        spoof_applied=applied, spoof_base_accepted=tr.base_accepted, rejected=rej,
        guard_log=tr.guard_log, events=tr.events,
    )


def run_one(name: str, params: ControllerParams | None = None,
            rig: RigParams | None = None) -> Figures:
    """Run the scenario called ``name`` and return its figures."""
    params = params if params is not None else load_params()
    rig = rig if rig is not None else load_rig()
    for sc in scenarios():
        if sc.name == name:
            return evaluate(sc, run_scenario(sc, params=params, rig=rig), params, rig)
    raise KeyError(f"fault scenario: expected one of {[s.name for s in scenarios()]}, "
                   f"but got {name!r}")


def run_all(names: list[str] | None = None, processes: int = 2) -> list[Figures]:
    """Run the matrix (or ``names``) in ``processes`` worker processes (1: in this one)."""
    names = names if names is not None else [s.name for s in scenarios()]
    if processes <= 1:
        return [run_one(n) for n in names]
    import multiprocessing as mp

    # close + join: the workers leave on the pool's sentinels. Leaving the ``with`` block
    # would terminate() them with SIGTERM, which a worker forked from a process that set
    # its own SIGTERM handler catches, and the pool then waits for it forever.
    pool = mp.get_context("fork").Pool(processes)
    try:
        out = pool.map(run_one, names, chunksize=1)
        pool.close()
        pool.join()
    finally:
        pool.terminate()
    return out


def markdown(figs: list[Figures]) -> str:
    """The matrix as a Markdown table."""
    head = ("| scenario | detect→HOLD [periods] | detect→valves safe / motor 0 [periods] | "
            "onset→HOLD [ms] | drift 5 s [mm] | relief yield [mm] | p_max [bar] | "
            "relief limit [bar] | recovered | result |")
    lines = [head, "|" + "---|" * 10]
    for f in figs:
        res = "pass" if f.passed else ("GAP" if f.gap else "FAIL")
        dp = "-" if f.detect_periods is None else str(f.detect_periods)
        lat = "-" if f.latency_ms is None else f"{f.latency_ms:.0f}"
        sp = "-" if f.safe_periods is None else f"{f.safe_periods} / {f.motor_periods}"
        yl = f"{f.yield_mm:.1f}" if f.yield_mm else "-"
        lines.append(f"| {f.name} | {dp} | {sp} | {lat} | {f.drift_mm:.3f} | {yl} | "
                     f"{f.p_max_bar:.1f} | "
                     f"{f.relief_limit_bar:.1f} | {'yes' if f.recovered else 'no'} | {res} |")
    return "\n".join(lines)
