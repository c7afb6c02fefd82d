"""The project's error hierarchy.

Every error raised on purpose by the project derives from :class:`EhaError`.
Messages follow the form ``"<where>: expected <X>, but got <Y>"``.
"""

from __future__ import annotations

from can_db import DbcError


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


class ProtocolError(EhaError, DbcError):
    """A CAN frame or DBC definition is invalid (the frame ID is named).

    It is a :class:`can_db.DbcError` too (a ``ValueError``), so ``except DbcError`` takes
    the database's own errors and the project's protocol errors alike.
    """


class DriveError(ProtocolError):
    """A drive failed its start-up checks or its configuration (the object is named)."""


class MissingDependencyError(EhaError, ImportError):
    """A selected backend needs an optional package that is not installed; the message
    names the setting, the package and the pip extra that brings it."""
