"""The drive interface: what the control loop asks of an inverter or a valve-driver backend.

python-can's ``BusABC`` idea: one abstract interface, swappable implementations chosen by
name (the table in :mod:`eha_ctrl.drives`). This module holds

- :class:`DriveFeedback`, :class:`ValveFeedback`: what the controller needs from each
  drive, with its age [s] (``inf``: never received);
- :class:`DriveIO`: the part of the loop's I/O edge (:class:`eha_ctrl.loop.BusIO`) a
  backend uses, and :class:`DriveHost`: what the start-up runner uses (protocols, so that
  the backends never import the loop);
- :class:`DriveBackend`: the abstract base of every backend;
- :class:`DriveSettings`: what a backend may need to be built (from the daemon's settings).

A backend factory is ``f(io) -> backend`` (a backend class itself, or a closure that
carries settings); :class:`~eha_ctrl.loop.BusIO` takes one as ``inverter=`` / ``valves=``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

import can

from eha_ctrl.drives.cia402_config import Cia402Config
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Command


@dataclass(frozen=True)
class DriveFeedback:
    """What the controller needs from the inverter, with its age [s] (inf = never)."""

    speed: float = math.nan  # [rad/s]
    torque: float = math.nan  # [N*m]
    state: int = 0  # 0 disabled, 1 enabled, 2 timeout stop, 3 fault
    age: float = math.inf


@dataclass(frozen=True)
class ValveFeedback:
    """What the controller needs from the valve driver, with its age [s]."""

    diff_pist: bool = False
    diff_rod: bool = False
    i_lh_pist: float = math.nan  # [A]
    i_lh_rod: float = math.nan  # [A]
    fault: bool = False
    age: float = math.inf


class FrameSink(Protocol):
    """Anything frames are sent on (a python-can bus, a test's stand-in)."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send one frame (``timeout`` [s], None: the bus's default)."""


class FrameSource(Protocol):
    """Anything frames are read from (a python-can bus, :class:`~.buses.MergedReader`)."""

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame, or None after ``timeout`` [s]."""


class DriveIO(Protocol):
    """What a backend uses of the loop's I/O edge (:class:`eha_ctrl.loop.BusIO`)."""

    @property
    def codec(self) -> Codec:
        """The project DBC's codec."""

    @property
    def rx(self) -> Receiver:
        """The receive path; ``rx.store`` holds the project frames' signals."""

    @property
    def tx(self) -> Transmitter:
        """The transmit path for the project DBC's frames (on the machine bus)."""

    @property
    def drive_bus(self) -> FrameSink:
        """The bus the inverter's own frames go on."""

    @property
    def valve_bus(self) -> FrameSink:
        """The bus the valve driver's own frames go on."""

    def fault_signals(self, message: str) -> list[str]:
        """The fault-bit signals (``*_Flt*``) of a project DBC message."""


FB = TypeVar("FB", DriveFeedback, ValveFeedback)


class DriveBackend(ABC, Generic[FB]):
    """An inverter (``DriveBackend[DriveFeedback]``) or valve-driver protocol
    (``DriveBackend[ValveFeedback]``).

    Every received frame goes to :meth:`feed`; every period the loop asks
    :meth:`feedback` and hands one command to :meth:`send`. Before the loop,
    :func:`eha_ctrl.drives.start_backends` calls :meth:`start` and then :meth:`poll` and
    :attr:`ready` / :attr:`error` until the drive is up. Times ``now`` are the loop's
    clock [s] (a constant in lockstep until the first SYNC).
    """

    @abstractmethod
    def feed(self, msg: can.Message, now: float) -> bool | str:
        """Take a received frame: False if it is not the backend's; True if it is; the
        logical input name (``"INV_Status"``, ``"VALVE_Status"``) if it completes the
        period's input in lockstep."""

    def answers_sync(self, msg: can.Message) -> bool:
        """True for a frame the drive sends when it samples on SYNC (a synchronous
        TPDO, a cyclic feedback frame), judged by its ID alone: :meth:`feed` is not
        called and nothing changes. Lockstep holds such a frame when it overtakes its
        SYNC."""
        return False

    @abstractmethod
    def feedback(self, now: float) -> FB:
        """The drive's feedback at ``now`` [s], with its age [s] (absent: the defaults)."""

    @abstractmethod
    def send(self, cmd: Command, now: float) -> None:
        """Transmit this period's command (speed [rad/s], torque limit [N*m], currents [A],
        Diff valves)."""

    def start(self, now: float) -> None:
        """Begin the start-up sequence (NMT, configuration); none by default."""
        return None

    def period_start(self, now: float) -> None:
        """The loop's SYNC of a period has gone out (real time with the loop as the
        period's clock); nothing by default."""
        return None

    def stop(self) -> None:
        """Shut the drive down (disable, leave OPERATIONAL); nothing by default."""
        return None

    def poll(self, now: float) -> None:
        """Check the start-up step in flight for its timeout; nothing by default."""
        return None

    @property
    def ready(self) -> bool:
        """Start-up done: the drive may be enabled (always, without a start-up)."""
        return True

    @property
    def error(self) -> str:
        """Why the start-up failed ('' while it runs or when it succeeded)."""
        return ""

    def startup_step(self) -> str:
        """The start-up step in flight, for a timeout message ('-': none)."""
        return "-"

    @classmethod
    def from_settings(cls, settings: DriveSettings) -> Callable[[DriveIO], DriveBackend[FB]]:
        """The backend factory for ``settings`` (validated where possible without a bus);
        by default the class itself (its constructor takes the I/O edge only)."""
        return cls  # a concrete subclass takes (io)

    @classmethod
    def check_settings(cls, settings: DriveSettings) -> None:
        """Check ``settings`` as far as possible without a bus (``eha-ctrl check``)."""
        cls.from_settings(settings)


InverterFactory = Callable[[DriveIO], DriveBackend[DriveFeedback]]
ValveFactory = Callable[[DriveIO], DriveBackend[ValveFeedback]]


@dataclass(frozen=True)
class DriveSettings:
    """What the backends may need to be built (the daemon fills it from its settings)."""

    period: float = 1e-3  #: [s] control period
    cia402: Cia402Config = field(default_factory=Cia402Config)  #: the CiA 402 backend's
    valve_mapping: str = ""  #: the mapped valve backend's mapping TOML


class DriveHost(Protocol):
    """What :func:`eha_ctrl.drives.start_backends` uses of the I/O edge."""

    @property
    def inverter(self) -> DriveBackend[DriveFeedback]:
        """The inverter backend."""

    @property
    def valves(self) -> DriveBackend[ValveFeedback]:
        """The valve-driver backend."""

    @property
    def reader(self) -> FrameSource:
        """Where the frames of every bus are read."""
