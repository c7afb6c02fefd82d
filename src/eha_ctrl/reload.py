"""Parameter reload of the running daemon (SIGHUP, ``eha-ctrl reload --pid N``).

:func:`reload_decision` is the pure check: a new parameter set is taken only while the
actuator is in HOLD or at rest (synchroniser idle, no motion request, motor at
standstill); during motion it is refused with the reason. The control period cannot
change while the loop runs. :class:`ParamReloader` is the loop's hook
(:attr:`eha_ctrl.loop.ControlLoop.between_steps`): the signal handler only marks a reload
as pending (:meth:`ParamReloader.request`); the file is read again and validated (in the
daemon in a thread of its own, off the loop's time), and before the next step after that
the check decides; if accepted, the new set is in force from that step on. A bad file is
rejected with its error (key, unit, bound) and the running parameters stay.

>>> from eha_ctrl.params import load_params
>>> from eha_ctrl.paramfile import replace
>>> old = load_params()
>>> new = replace(old, {"position.kp": 2 * old.position.kp})
>>> d = reload_decision(MotionState(hold=True), old, new)
>>> d.accepted, [c[0] for c in d.changes]
(True, ['position.kp'])
>>> reload_decision(MotionState(phase=Phase.LIVE, v_request=0.05), old, new).accepted
False
"""

from __future__ import annotations

import logging
import math
import os
import signal
import threading
from typing import Any, NamedTuple

from eha_ctrl.errors import EhaError, ParamError
from eha_ctrl.paramfile import flatten, unit_of
from eha_ctrl.params import ControllerParams, load_params
from eha_ctrl.stepper import ControllerStep
from eha_ctrl.types import Phase

__all__ = ["STANDSTILL_SPEED", "MotionState", "ParamReloader", "ReloadDecision",
           "motion_state", "param_changes", "reload_decision", "send_reload"]

log = logging.getLogger("eha_ctrl")

#: a motor speed below this counts as standstill [rad/s] (about 5 rpm)
STANDSTILL_SPEED = 0.5
#: keys that cannot change while the loop runs (the loop's period is fixed at start)
FIXED_KEYS = ("period",)


class MotionState(NamedTuple):
    """What the reload check needs of the running actuator."""

    hold: bool = False  # supervisor HOLD
    phase: Phase = Phase.IDLE  # synchroniser phase
    v_request: float = 0.0  # host's velocity request [m/s]
    position_request: bool = False  # the host asks for a position
    speed: float = 0.0  # measured motor speed [rad/s]


class ReloadDecision(NamedTuple):
    """``changes``: (key, old, new, unit) of every changed key, in key order."""

    accepted: bool
    changes: tuple[tuple[str, Any, Any, str], ...]
    reason: str


def param_changes(old: ControllerParams,
                  new: ControllerParams) -> tuple[tuple[str, Any, Any, str], ...]:
    """(dotted key, old value, new value, unit) of every key that differs."""
    a, b = flatten(old), flatten(new)
    return tuple((k, a[k], b[k], unit_of(ControllerParams, k)) for k in sorted(a)
                 if a[k] != b[k])


def reload_decision(state: MotionState, old: ControllerParams,
                    new: ControllerParams) -> ReloadDecision:
    """Whether ``new`` may replace ``old`` now (see module doc)."""
    changes = param_changes(old, new)
    if not changes:
        return ReloadDecision(True, (), "no parameter changed")
    fixed = [c for c in changes if c[0] in FIXED_KEYS]
    if fixed:
        k, a, b, unit = fixed[0]
        return ReloadDecision(False, changes, f"key '{k}' [{unit}]: expected {a!r} (fixed "
                              f"while the loop runs), but got {b!r}")
    if state.hold:
        return ReloadDecision(True, changes, "in HOLD")
    at_rest = (state.phase == Phase.IDLE and state.v_request == 0.0
               and not state.position_request and abs(state.speed) < STANDSTILL_SPEED)
    if at_rest:
        return ReloadDecision(True, changes, "at standstill without a motion request")
    pos = ", a position request" if state.position_request else ""
    return ReloadDecision(
        False, changes,
        f"expected HOLD or standstill without a motion request, but got phase "
        f"{Phase(state.phase).name}, velocity request {state.v_request:.4g} m/s{pos}, "
        f"motor speed {state.speed:.3g} rad/s")


def motion_state(step: ControllerStep) -> MotionState:
    """The running state of a :class:`ControllerStep` (at rest before its first step)."""
    r, s, st = step.last_request, step.last_sensors, step.state
    return MotionState(
        hold=st.sup.hold, phase=st.sync.phase,
        v_request=0.0 if r is None else r.v,
        position_request=r is not None and not math.isnan(r.x_ref),
        speed=0.0 if s is None or math.isnan(s.speed) else s.speed)


class ParamReloader:
    """The loop's reload hook for ``step``, reading ``path`` (None: the shipped file)."""

    def __init__(self, step: ControllerStep, path: str | os.PathLike[str] | None, *,
                 background: bool = False) -> None:
        """``background``: read and validate the file in a thread of its own, so the loop
        only decides and swaps the parameter set (the daemon); else all before a step."""
        self.step = step
        self.path = path
        self.background = background
        self.pending = False
        self.last: ReloadDecision | None = None  # the last decision (None: file rejected)
        self.thread: threading.Thread | None = None
        self._loaded: ControllerParams | ParamError | None = None

    def request(self, signum: int = 0, frame: object = None) -> None:
        """Mark a reload pending (safe in a signal handler: sets a flag only)."""
        self.pending = True

    def __call__(self) -> None:
        """Before a step: carry out a pending reload (in the background: start reading the
        file, and apply it at the first step after it was read)."""
        if not self.background:
            if self.pending:
                self.pending = False
                self.reload()
            return
        if self.thread is not None and not self.thread.is_alive():
            self.thread = None
            loaded, self._loaded = self._loaded, None
            if loaded is not None:
                self.apply(loaded)
        if self.pending and self.thread is None:
            self.pending = False
            self.thread = threading.Thread(target=self._load, name="eha-reload", daemon=True)
            self.thread.start()

    def _load(self) -> None:
        try:
            self._loaded = load_params(self.path)
        except ParamError as exc:
            self._loaded = exc

    def reload(self) -> ReloadDecision | None:
        """Read, check and apply the file now; None if the file was rejected."""
        try:
            new = load_params(self.path)
        except ParamError as exc:
            return self.apply(exc)
        return self.apply(new)

    def apply(self, new: ControllerParams | ParamError) -> ReloadDecision | None:
        """Check and apply a loaded set (or log the error of a file that did not load)."""
        where = self.path if self.path is not None else "the shipped parameters"
        if isinstance(new, ParamError):
            log.error("parameter reload rejected, the running parameters stay: %s", new)
            self.last = None
            return None
        d = reload_decision(motion_state(self.step), self.step.params, new)
        self.last = d
        if not d.accepted:
            log.warning("parameter reload of %s refused: %s", where, d.reason)
            return d
        for key, a, b, unit in d.changes:
            log.info("parameter %s [%s]: %r -> %r", key, unit, a, b)
        if d.changes:
            self.step.use_params(new)
        log.info("parameter reload of %s accepted (%s): %d changed", where, d.reason,
                 len(d.changes))
        return d


def send_reload(pid: int) -> None:
    """Ask the daemon ``pid`` to reload its parameter file (SIGHUP)."""
    if pid <= 0:
        raise EhaError(f"--pid: expected a process ID > 0, but got {pid}")
    try:
        os.kill(pid, signal.SIGHUP)
    except ProcessLookupError:
        raise EhaError(f"--pid: expected a running daemon, but got no process {pid}") from None
    except PermissionError:
        raise EhaError(f"--pid: expected a process this user may signal, but got {pid} "
                       "(permission denied)") from None
