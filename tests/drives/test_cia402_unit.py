"""CiA 402 power state machine (controller and device side), settings and EDS checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from eha_ctrl.drives.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    STATUSWORD_OF,
    Cia402Config,
    DriveError,
    PowerState,
    check_eds,
    cob_ids,
    controlword,
    default_eds,
    power_state,
)
from firmware_model.cia402 import device_transition

S = PowerState


@pytest.mark.parametrize("sw, state", [
    (0x0000, S.NOT_READY), (0x0250, S.SWITCH_ON_DISABLED), (0x0231, S.READY_TO_SWITCH_ON),
    (0x0233, S.SWITCHED_ON), (0x0237, S.OPERATION_ENABLED), (0x0217, S.QUICK_STOP_ACTIVE),
    (0x021F, S.FAULT_REACTION_ACTIVE), (0x0218, S.FAULT), (0x0208, S.FAULT),
])
def test_statusword_decodes_to_the_power_state(sw: int, state: PowerState) -> None:
    assert power_state(sw) == state


@pytest.mark.parametrize("state", list(S))
def test_the_device_reports_what_the_master_decodes(state: PowerState) -> None:
    assert power_state(STATUSWORD_OF[state] | 0x0200) == state


@pytest.mark.parametrize("state, enable, reset, last, cw", [
    (S.SWITCH_ON_DISABLED, True, False, 0, CW_SHUTDOWN),
    (S.READY_TO_SWITCH_ON, True, False, 0, CW_SWITCH_ON),
    (S.SWITCHED_ON, True, False, 0, CW_ENABLE_OPERATION),
    (S.OPERATION_ENABLED, True, False, 0, CW_ENABLE_OPERATION),
    (S.OPERATION_ENABLED, False, False, 0, CW_SHUTDOWN),
    (S.FAULT, True, False, 0, CW_DISABLE_VOLTAGE),  # no reset without the request
    (S.FAULT, True, True, 0, CW_FAULT_RESET),
    (S.FAULT, True, True, CW_FAULT_RESET, CW_DISABLE_VOLTAGE),  # edge: bit 7 low again
    (S.QUICK_STOP_ACTIVE, True, False, 0, CW_SHUTDOWN),
])
def test_controlword_table(state: PowerState, enable: bool, reset: bool, last: int,
                           cw: int) -> None:
    assert controlword(state, enable, reset, last) == cw


def test_master_and_device_reach_operation_enabled_in_three_syncs() -> None:
    state, cw = S.SWITCH_ON_DISABLED, 0
    for _ in range(3):
        new = controlword(state, True, False, cw)
        state, cw = device_transition(state, new, cw, False), new
    assert state == S.OPERATION_ENABLED


@pytest.mark.parametrize("state, cw, last, cause, to", [
    (S.OPERATION_ENABLED, 0x0000, 0x0F, False, S.SWITCH_ON_DISABLED),  # disable voltage
    (S.OPERATION_ENABLED, 0x0002, 0x0F, False, S.QUICK_STOP_ACTIVE),
    (S.OPERATION_ENABLED, 0x0006, 0x0F, False, S.READY_TO_SWITCH_ON),
    (S.OPERATION_ENABLED, 0x0007, 0x0F, False, S.SWITCHED_ON),
    (S.FAULT, 0x0080, 0x0000, True, S.FAULT),  # cause still there
    (S.FAULT, 0x0080, 0x0000, False, S.SWITCH_ON_DISABLED),
    (S.FAULT, 0x000F, 0x0000, False, S.FAULT),  # enable does not leave a fault
    (S.SWITCH_ON_DISABLED, 0x000F, 0x0000, False, S.SWITCH_ON_DISABLED),  # no shortcut
])
def test_device_transitions(state: PowerState, cw: int, last: int, cause: bool,
                            to: PowerState) -> None:
    assert device_transition(state, cw, last, cause) == to


def test_node_id_whose_cob_ids_collide_with_the_dbc_is_rejected() -> None:
    with pytest.raises(DriveError, match=r"RPDO1 0x210 = VALVE_Status"):
        check_eds(Cia402Config(node_id=0x10))
    with pytest.raises(DriveError, match=r"node_id.*expected 1 <= node_id <= 127, but got 0"):
        Cia402Config(node_id=0).validate()
    assert cob_ids(5)["TPDO1"] == 0x185
    check_eds(Cia402Config(node_id=5))


def test_eds_without_a_needed_object_is_named(tmp_path: Path) -> None:
    text = default_eds().read_text()
    start = text.index("[6077]")
    end = text.index("[", start + 1)
    bad = tmp_path / "no_torque.eds"
    bad.write_text(text[:start] + text[end:])
    with pytest.raises(DriveError, match=r"expected object 0x6077:0 \(torque actual value\)"):
        check_eds(Cia402Config(eds=str(bad)))


def test_bad_settings_name_the_key() -> None:
    with pytest.raises(DriveError, match="'mode': expected one of"):
        Cia402Config(mode="cst").validate()
    with pytest.raises(DriveError, match="'heartbeat_timeout'"):
        Cia402Config(heartbeat_period=0.05, heartbeat_timeout=0.05).validate()
