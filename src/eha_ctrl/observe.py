"""The loop's internal signals, off the real-time path: a bounded queue and one sample.

After each step the loop hands an :class:`Observation` (references to the period's
immutable inputs, outputs and controller state, nothing computed) to
:meth:`LiveQueue.put`, which never waits: when the queue is full the newest observation
is dropped and counted (:attr:`LiveQueue.drops`). A consumer (:mod:`eha_ctrl.live`)
takes observations with :meth:`LiveQueue.get` and turns each into a flat sample with
:func:`sample_of` -- the boundaries are computed there, on the consumer's time.

:data:`SIGNALS` names every field of a sample with its unit; docs/live.md explains them.

>>> q = LiveQueue(maxsize=1)
>>> q.put("a"), q.put("b"), q.drops
(True, False, 1)
"""

from __future__ import annotations

import math
import queue
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol

from eha_ctrl.boundaries import p_bound_acc, p_bound_fric, p_bound_motor, speed_max_power
from eha_ctrl.controller import ControllerState
from eha_ctrl.params import ControllerParams
from eha_ctrl.speed_sync import LIMIT_POWER, LIMIT_SPEED, leakage_of
from eha_ctrl.stepper import ControllerStep
from eha_ctrl.types import Command, Phase, Request, Sensors, Status

__all__ = ["SIGNALS", "LiveQueue", "LoopObserver", "Observation", "Sink", "StepObserver",
           "json_schema", "sample_of"]

BAR = 1e5  # [Pa]

#: the loop's hook after each step: (step, t [s], sensors, request, command, status, overruns)
LoopObserver = Callable[[int, float, Sensors, Request, Command, Status, int], None]

#: every field of a sample: name -> (unit, meaning)
SIGNALS: dict[str, tuple[str, str]] = {
    "step": ("-", "period number since the loop started (0 = first step)"),
    "t": ("s", "loop time of the period"),
    "quadrant": ("-", "live quadrant (0 none, 1..4 Q1..Q4)"),
    "quadrant_requested": ("-", "quadrant the hysteresis asks for"),
    "phase": ("-", "synchroniser phase (eha_ctrl.types.Phase)"),
    "phase_name": ("-", "synchroniser phase by name"),
    "hold": ("-", "supervisor HOLD (1) or not (0)"),
    "faults": ("-", "fault bits, active and latched (eha_ctrl.types.Fault)"),
    "p_load": ("bar", "filtered load pressure p_pist - alpha * p_rod"),
    "p_pist": ("bar", "piston chamber pressure"),
    "p_rod": ("bar", "rod chamber pressure"),
    "p_acc": ("bar", "accumulator pressure"),
    "x": ("m", "rod position"),
    "v_request": ("m/s", "host's velocity request"),
    "x_request": ("m", "host's position request (null: velocity mode)"),
    "v_loop": ("m/s", "velocity the loops work on (request after position loop and limits)"),
    "throttle_integ": ("A", "active-throttling PI integrator"),
    "throttle_engaged": ("-", "active throttling engaged"),
    "throttle_p_load": ("bar", "slow load-pressure filter of the throttle set-point"),
    "position_integ": ("m/s", "outer position loop integrator"),
    "prepress_integ": ("rad/s", "pre-pressurisation loop integrator"),
    "speed_v_cmd": ("m/s", "rate-limited velocity of the speed synchronisation"),
    "leakage": ("m^3/(s*Pa)", "leakage coefficient in use (online estimate)"),
    "p_bound_fric": ("bar", "zero-load boundary (friction only) at v_loop"),
    "p_bound_acc": ("bar", "accumulator boundary at v_loop and p_acc"),
    "p_bound_motor": ("bar", "motor-mode boundary at v_loop and p_acc"),
    "w_max_power": ("rad/s", "largest motor speed within the power limit at p_a - p_b"),
    "limit_speed": ("-", "speed limit active"),
    "limit_power": ("-", "power limit active"),
    "cmd_speed": ("rad/s", "motor speed command"),
    "cmd_torque_limit": ("N*m", "inverter torque limit"),
    "cmd_i_lh_pist": ("A", "piston-side load-holding valve current"),
    "cmd_i_lh_rod": ("A", "rod-side load-holding valve current"),
    "cmd_diff_pist": ("-", "piston-side differential valve on"),
    "cmd_diff_rod": ("-", "rod-side differential valve on"),
    "age_pressure": ("s", "age of the pressures (null: never received)"),
    "age_position": ("s", "age of the rod position"),
    "age_drive": ("s", "age of the inverter status"),
    "age_valves": ("s", "age of the valve-driver status"),
    "age_request": ("s", "age of the host's motion request"),
    "overruns": ("-", "loop overruns so far"),
    "live_drops": ("-", "observations the live queue dropped so far"),
}


class Observation(NamedTuple):
    """One period as the loop saw it (references only; see module doc)."""

    step: int
    t: float  # [s]
    state: ControllerState
    sensors: Sensors
    request: Request
    command: Command
    status: Status
    overruns: int
    params: ControllerParams


class LiveQueue:
    """A bounded queue the loop puts observations into without ever waiting."""

    def __init__(self, maxsize: int = 4096) -> None:
        """``maxsize``: observations held [-] (about 4 s at 1 kHz by default)."""
        self._q: queue.Queue[Any] = queue.Queue(maxsize=maxsize)
        self.drops = 0  # observations dropped because the queue was full
        self.puts = 0

    def put(self, item: Any) -> bool:
        """Queue ``item``; False (and one more drop) if the queue is full."""
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.drops += 1
            return False
        self.puts += 1
        return True

    def __call__(self, obs: Observation) -> None:
        self.put(obs)

    def get(self, timeout: float | None = None) -> Any:
        """The oldest item, waiting up to ``timeout`` [s]; None if there is none."""
        try:
            return self._q.get(timeout=timeout)
        except queue.Empty:
            return None

    def __len__(self) -> int:
        return self._q.qsize()


class Sink(Protocol):
    """Where observations go: :class:`LiveQueue` or anything with its ``put``."""

    def put(self, item: Any) -> bool: ...


class StepObserver:
    """The loop's hook (:data:`LoopObserver`) for a :class:`ControllerStep`: each step's
    observation, with the controller state and parameters after it, into ``sink``."""

    def __init__(self, sink: Sink, step: ControllerStep) -> None:
        self.sink = sink
        self.step = step

    def __call__(self, k: int, t: float, sensors: Sensors, request: Request, command: Command,
                 status: Status, overruns: int) -> None:
        self.sink.put(Observation(k, t, self.step.state, sensors, request, command, status,
                                  overruns, self.step.params))


def _finite(v: float) -> float | None:
    """JSON has no NaN or infinity: a missing value is null."""
    return v if math.isfinite(v) else None


def sample_of(obs: Observation, drops: int = 0) -> dict[str, float | int | str | None]:
    """The flat sample of one observation (fields and units: :data:`SIGNALS`)."""
    st, s, r, c, status, p = (obs.state, obs.sensors, obs.request, obs.command,
                              obs.status, obs.params)
    a = p.actuator
    v = status.v_req
    p_acc = s.p_acc if math.isfinite(s.p_acc) else 0.0
    dp = s.p_a - s.p_b
    out: dict[str, float | int | str | None] = {
        "step": obs.step, "t": obs.t,
        "quadrant": int(status.live), "quadrant_requested": int(status.requested),
        "phase": int(status.phase), "phase_name": Phase(status.phase).name,
        "hold": int(status.hold), "faults": int(status.faults),
        "p_load": status.p_load / BAR, "p_pist": _finite(s.p_pist / BAR),
        "p_rod": _finite(s.p_rod / BAR), "p_acc": _finite(s.p_acc / BAR), "x": _finite(s.x),
        "v_request": r.v, "x_request": _finite(r.x_ref), "v_loop": v,
        "throttle_integ": st.thr.integ, "throttle_engaged": int(status.throttle_engaged),
        "throttle_p_load": st.thr.p_load / BAR, "position_integ": st.pos.integ,
        "prepress_integ": st.spd.pp_integ, "speed_v_cmd": st.spd.v_cmd,
        "leakage": leakage_of(st.spd, p),
        "p_bound_fric": p_bound_fric(a, v) / BAR,
        "p_bound_acc": p_bound_acc(a, v, p_acc) / BAR,
        "p_bound_motor": p_bound_motor(a, v, p_acc) / BAR,
        "w_max_power": (_finite(speed_max_power(a, dp, p.speed.power_margin))
                        if math.isfinite(dp) else None),
        "limit_speed": int(bool(status.limits & LIMIT_SPEED)),
        "limit_power": int(bool(status.limits & LIMIT_POWER)),
        "cmd_speed": c.speed, "cmd_torque_limit": c.torque_limit,
        "cmd_i_lh_pist": c.i_lh_pist, "cmd_i_lh_rod": c.i_lh_rod,
        "cmd_diff_pist": int(c.diff_pist), "cmd_diff_rod": int(c.diff_rod),
        "age_pressure": _finite(s.age_pressure), "age_position": _finite(s.age_position),
        "age_drive": _finite(s.age_drive), "age_valves": _finite(s.age_valves),
        "age_request": _finite(r.age),
        "overruns": obs.overruns, "live_drops": drops,
    }
    for k, val in out.items():  # JSON has no NaN or infinity: null
        if isinstance(val, float) and not math.isfinite(val):
            out[k] = None
    return out


def json_schema() -> dict[str, Any]:
    """The JSON schema of a sample (for the Foxglove channel)."""
    props: dict[str, Any] = {}
    for name, (unit, doc) in SIGNALS.items():
        kind = "string" if name == "phase_name" else "number"
        props[name] = {"type": [kind, "null"], "description": f"{doc} [{unit}]"}
    return {"type": "object", "title": "eha_ctrl.Sample", "properties": props}
