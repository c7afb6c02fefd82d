"""Shared value types of the controller: quadrants, phases, faults, inputs and outputs.

Everything here is an immutable value. Units are SI: pressures [Pa abs], positions [m],
velocities [m/s], motor speed [rad/s], torque [N*m], currents [A], times and ages [s].

Every input stream carries its age (time since its last fresh sample). The supervisor
treats a stream older than its limit as *absent*: the controller then goes to HOLD and
never runs its loops on the old value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple


class Quadrant(IntEnum):
    """Operating quadrant (docs/physics.md); NONE = standstill, load held by closed LH valves."""

    NONE = 0
    Q1 = 1  # extend, resistive, pump mode, piston side high
    Q2 = 2  # extend, assistive, motor mode, rod side high
    Q3 = 3  # retract, resistive, pump mode, rod side high
    Q4 = 4  # retract, assistive, motor mode, piston side high


class Valve(IntEnum):
    """How the synchroniser drives one load-holding valve."""

    CLOSED = 0
    OPEN = 1  # fully open (peak current first, then hold current)
    METER = 2  # metering by the active-throttling PI (pump quadrants)
    FIELD = 3  # meter-out by the characteristic field at the measured drop (bridge)
    PRESET = 4  # characteristic field at the throttle drop set-point of the target quadrant


class Motor(IntEnum):
    """How the synchroniser wants the motor speed made."""

    ZERO = 0  # speed request 0 (leakage compensation only)
    FOLLOW = 1  # displacement control of the velocity request in the given quadrant
    PREPRESS = 2  # speed from a pressure loop on the pump port to be pre-pressurised
    RUNDOWN = 3  # the leakage make-up scaled by the fraction left (stop: 1 -> 0)


class Phase(IntEnum):
    """Phase of the synchroniser (timed chain of a quadrant switch)."""

    IDLE = 0  # standstill, valves closed
    LIVE = 1  # the quadrant in ``live`` is in force
    PRESET = 2  # outflow valve moved to the target quadrant's metering opening
    BREAK = 3  # old differential valve closing (both closed)
    MAKE = 4  # new differential valve opening
    PREPRESS = 5  # pump port brought to the chamber pressure (rest)
    OPENING = 6  # LH valve opening with peak current
    CLOSING = 7  # going to standstill: LH valves closing
    HOLD = 8  # supervisor hold: motor 0, LH closed, Diff valves de-energised


# The members as module constants, for the per-period code to import: a global lookup is
# cheaper than an attribute lookup on an Enum class.
Q_NONE, Q_Q1, Q_Q2, Q_Q3, Q_Q4 = (Quadrant.NONE, Quadrant.Q1, Quadrant.Q2, Quadrant.Q3,
                                  Quadrant.Q4)
V_CLOSED, V_OPEN, V_METER, V_FIELD, V_PRESET = (Valve.CLOSED, Valve.OPEN, Valve.METER,
                                                Valve.FIELD, Valve.PRESET)
M_ZERO, M_FOLLOW, M_PREPRESS, M_RUNDOWN = (Motor.ZERO, Motor.FOLLOW, Motor.PREPRESS,
                                            Motor.RUNDOWN)
P_IDLE, P_LIVE, P_PRESET, P_BREAK, P_MAKE = (Phase.IDLE, Phase.LIVE, Phase.PRESET, Phase.BREAK,
                                             Phase.MAKE)
P_PREPRESS, P_OPENING, P_CLOSING, P_HOLD = (Phase.PREPRESS, Phase.OPENING, Phase.CLOSING,
                                            Phase.HOLD)


class Fault(IntFlag):
    """Causes the supervisor knows; any of them drives HOLD."""

    NONE = 0
    STALE_PRESSURE = 1
    STALE_POSITION = 2
    STALE_DRIVE = 4
    STALE_VALVES = 8
    STALE_REQUEST = 16
    IMPLAUSIBLE = 32
    OVERPRESSURE = 64
    ACC_LOW = 128
    ACC_HIGH = 256
    DRIVE_FAULT = 512
    SYNC_TIMEOUT = 1024
    OVERTEMPERATURE = 2048
    VALVE_FAULT = 4096  # the valve driver reports a coil fault (open or short circuit)


#: ``new_record(Cls, (every field, in order))`` builds the named tuple ``Cls`` in about 40 %
#: of the time ``Cls(...)`` takes (no Python-level ``__new__``, no defaults, no count
#: check): the blocks build their per-period states and outputs with it
new_record = tuple.__new__


class Sensors(NamedTuple):
    """One control period's measurements, each stream with its age [s].

    Streams: pressures (p_*), position (x), drive (speed, torque, inverter_state),
    valve driver (diff_*_fb), temperature (oil_temp, NaN if not fitted).
    A named tuple, like the blocks' states: one is built every period, and a named tuple
    is built in a fifth of the time of a frozen dataclass (``s._replace(...)`` for a
    changed copy).
    """

    p_pist: float
    p_rod: float
    p_a: float
    p_b: float
    p_acc: float
    x: float
    speed: float = 0.0
    torque: float = 0.0
    inverter_state: int = 1  # 0 disabled, 1 enabled, 2 timeout stop, 3 fault
    diff_pist_fb: bool = False
    diff_rod_fb: bool = False
    valve_fault: bool = False  # the valve driver reports a coil fault
    oil_temp: float = math.nan  # [K]
    age_pressure: float = 0.0
    age_position: float = 0.0
    age_drive: float = 0.0
    age_valves: float = 0.0


class Request(NamedTuple):
    """What the host asks: velocity feed-forward [m/s], optional position [m] (NaN = none)."""

    v: float = 0.0
    x_ref: float = math.nan
    reset: bool = False
    age: float = 0.0


#: the inverter torque limit [N*m] sent with the safe state (HOLD: motor held at zero speed);
#: the simulated rig's inverter starts with it as well
HOLD_TORQUE_LIMIT = 30.0


class Command(NamedTuple):
    """Motor and valve commands of one period (to the inverter and valve driver)."""

    speed: float = 0.0  # [rad/s], + = pump B -> A (extending)
    enable: bool = False
    torque_limit: float = 0.0  # [N*m]
    i_lh_pist: float = 0.0  # [A]
    i_lh_rod: float = 0.0  # [A]
    diff_pist: bool = False
    diff_rod: bool = False


class Status(NamedTuple):
    """Status record of one period (bus and logs)."""

    live: Quadrant = Quadrant.NONE
    requested: Quadrant = Quadrant.NONE
    phase: Phase = Phase.IDLE
    faults: int = 0  # bit set of Fault (active now and latched since the last reset)
    hold: bool = False
    v_req: float = 0.0  # velocity the loops work on [m/s]
    p_load: float = 0.0  # filtered load pressure [Pa]
    throttle_engaged: bool = False
    limits: int = 0  # bit set of active limits (see speed_sync.LIMIT_*)


@dataclass(frozen=True, slots=True)
class Event:
    """Something worth a log line: a quadrant request, a live switch, a fault, a reset."""

    t: float
    kind: str
    detail: str


NO_EVENTS: tuple[Event, ...] = ()
