"""The composed controller with its state, as the daemon loop's step.

:class:`ControllerStep` is the ``step(sensors, request, t) -> (command, status)`` the loop
calls (:data:`eha_ctrl.loop.StepFn`). It keeps the controller state between periods and
the last inputs, so that the live view (:mod:`eha_ctrl.observe`) can read the internal
signals after a step and a parameter reload (:mod:`eha_ctrl.reload`) can tell whether the
actuator is at rest. Reading them changes nothing: the step is the pure
:meth:`eha_ctrl.controller.Controller.step`, bit-identical with or without an observer.
"""

from __future__ import annotations

import logging

from eha_ctrl.controller import Controller, ControllerState
from eha_ctrl.params import ControllerParams
from eha_ctrl.types import Command, Request, Sensors, Status

__all__ = ["ControllerStep"]

log = logging.getLogger("eha_ctrl")


class ControllerStep:
    """The controller and its state between periods (see module doc)."""

    def __init__(self, params: ControllerParams) -> None:
        self.ctrl = Controller(params)
        self.state: ControllerState = self.ctrl.initial_state()
        #: the last period's inputs (None before the first step)
        self.last_sensors: Sensors | None = None
        self.last_request: Request | None = None

    @property
    def params(self) -> ControllerParams:
        """The parameters in force."""
        return self.ctrl.params

    def __call__(self, sensors: Sensors, request: Request, t: float) -> tuple[Command, Status]:
        """One period; ``t`` [s] is the loop's time (the controller keeps its own)."""
        self.state, cmd, status, events = self.ctrl.step(self.state, sensors, request)
        self.last_sensors = sensors
        self.last_request = request
        for e in events:
            log.info("%s %s", e.kind, e.detail)
        return cmd, status

    def use_params(self, params: ControllerParams) -> None:
        """Run the next periods on ``params``; the state carries over."""
        self.ctrl = Controller(params)
