"""The project's error hierarchy.

Every error raised on purpose by the project derives from :class:`EhaError`.
Messages follow the form ``"<where>: expected <X>, but got <Y>"``.
"""

from __future__ import annotations


class EhaError(Exception):
    """Base class of all errors raised by the project."""


class ParamError(EhaError, ValueError):
    """A parameter file or parameter value is invalid (key, unit and bound are named)."""


class SimulationError(EhaError, RuntimeError):
    """The plant integrator failed (Newton did not converge, state not finite)."""


class RecordingError(EhaError, ValueError):
    """A recording could not be read (the file and the line or frame are named)."""


class BusError(EhaError, OSError):
    """A CAN bus could not be opened (interface and channel are named)."""


class ProtocolError(EhaError, ValueError):
    """A CAN frame or DBC definition is invalid (the frame ID is named)."""
