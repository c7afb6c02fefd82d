"""The CiA 402 power state machine (CiA 402-2, Fig. 4) as tables, for master and device.

- :class:`PowerState` and :data:`STATUSWORD_TABLE`: which state a statusword reports
  (:func:`power_state`); :data:`STATUSWORD_OF`: what a drive reports in each state;
- :data:`CONTROLWORD_TABLE`: the controlword that takes the drive one transition towards
  the wanted state (:func:`controlword`, first match wins);
- :func:`feedback_state`: the controller's inverter state for a power state.
"""

from __future__ import annotations

from enum import IntEnum


class PowerState(IntEnum):
    """CiA 402 power drive system states (from the statusword)."""

    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


#: statusword (mask, value) -> state, first match wins (CiA 402-2, Table 30)
STATUSWORD_TABLE: tuple[tuple[int, int, PowerState], ...] = (
    (0x4F, 0x00, PowerState.NOT_READY),
    (0x4F, 0x40, PowerState.SWITCH_ON_DISABLED),
    (0x6F, 0x21, PowerState.READY_TO_SWITCH_ON),
    (0x6F, 0x23, PowerState.SWITCHED_ON),
    (0x6F, 0x27, PowerState.OPERATION_ENABLED),
    (0x6F, 0x07, PowerState.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, PowerState.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, PowerState.FAULT),
)

#: the statusword a drive reports in each state (bits 0..6; bit 4 voltage enabled, bit 5
#: quick stop inactive where the state allows)
STATUSWORD_OF: dict[PowerState, int] = {
    PowerState.NOT_READY: 0x00,
    PowerState.SWITCH_ON_DISABLED: 0x40,
    PowerState.READY_TO_SWITCH_ON: 0x21,
    PowerState.SWITCHED_ON: 0x23,
    PowerState.OPERATION_ENABLED: 0x37,
    PowerState.QUICK_STOP_ACTIVE: 0x17,
    PowerState.FAULT_REACTION_ACTIVE: 0x0F,
    PowerState.FAULT: 0x08,
}

CW_DISABLE_VOLTAGE = 0x0000
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080



def power_state(statusword: int) -> PowerState:
    """The power state a statusword reports.

    >>> power_state(0x0237).name, power_state(0x0250).name, power_state(0x0218).name
    ('OPERATION_ENABLED', 'SWITCH_ON_DISABLED', 'FAULT')
    """
    for mask, value, state in STATUSWORD_TABLE:
        if statusword & mask == value:
            return state
    return PowerState.NOT_READY  # pragma: no cover - the table covers every pattern


#: (state, enable wanted, reset wanted) guards -> controlword; first match wins.
#: ``None`` matches anything. The fault reset is an edge: see :func:`controlword`.
CONTROLWORD_TABLE: tuple[tuple[PowerState | None, bool | None, bool | None, int], ...] = (
    (PowerState.FAULT, None, True, CW_FAULT_RESET),
    (PowerState.FAULT, None, None, CW_DISABLE_VOLTAGE),
    (PowerState.FAULT_REACTION_ACTIVE, None, None, CW_DISABLE_VOLTAGE),
    (None, False, None, CW_SHUTDOWN),
    (PowerState.NOT_READY, True, None, CW_DISABLE_VOLTAGE),
    (PowerState.SWITCH_ON_DISABLED, True, None, CW_SHUTDOWN),
    (PowerState.READY_TO_SWITCH_ON, True, None, CW_SWITCH_ON),
    (PowerState.SWITCHED_ON, True, None, CW_ENABLE_OPERATION),
    (PowerState.OPERATION_ENABLED, True, None, CW_ENABLE_OPERATION),
    (PowerState.QUICK_STOP_ACTIVE, True, None, CW_SHUTDOWN),
)


def controlword(state: PowerState, enable: bool, reset: bool, last: int) -> int:
    """The controlword of this period: one transition towards the wanted state.

    A fault reset needs a rising edge of bit 7, so after a period with the bit set the
    next one clears it (the drive sees 0 -> 1 -> 0 -> 1 while the reset is wanted).

    >>> hex(controlword(PowerState.SWITCH_ON_DISABLED, True, False, 0))
    '0x6'
    >>> [hex(controlword(PowerState.FAULT, True, True, last)) for last in (0, 0x80)]
    ['0x80', '0x0']
    """
    for st, en, rs, cw in CONTROLWORD_TABLE:
        if (st is None or st == state) and (en is None or en == enable) and (
                rs is None or rs == reset):
            if cw == CW_FAULT_RESET and last & CW_FAULT_RESET:
                return CW_DISABLE_VOLTAGE
            return cw
    return CW_DISABLE_VOLTAGE  # pragma: no cover - the table ends with catch-alls


def feedback_state(ps: PowerState) -> int:
    """The controller's inverter state for a power state: 1 enabled, 2 quick stop, 3 fault,
    0 otherwise (a heartbeat loss is 3 as well, see
    :meth:`eha_ctrl.drives.cia402.Cia402Inverter.feedback`)."""
    if ps in (PowerState.FAULT, PowerState.FAULT_REACTION_ACTIVE):
        return 3
    return {PowerState.OPERATION_ENABLED: 1, PowerState.QUICK_STOP_ACTIVE: 2}.get(ps, 0)
