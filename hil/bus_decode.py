"""A CAN recording of the rig, decoded through the DBC into per-period channels.

Every period the sensor node ends with ``SENS_Motion``; one row is emitted there,
holding the latest value of every signal (SI units, as the codec gives them) under
the rig's channel names (``hil.plant.layout.MEAS_NAMES``) plus the controller's
commands (``cmd_*``) and, where present, the controller status (``ctrl_*``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import can
import numpy as np

from eha_ctrl.errors import ProtocolError, RecordingError
from eha_ctrl.io.codec import Codec
from hil.recordings import Recording

#: channel -> (DBC signal, unit)
CHANNELS: dict[str, tuple[str, str]] = {
    "p_pist": ("Press_Pist", "Pa"),
    "p_rod": ("Press_Rod", "Pa"),
    "p_A": ("Press_A", "Pa"),
    "p_B": ("Press_B", "Pa"),
    "p_acc": ("Press_Acc", "Pa"),
    "x": ("Motion_RodPosition", "m"),
    "f_lc": ("Motion_Force", "N"),
    "speed": ("InvSt_Speed", "rad/s"),
    "torque": ("InvSt_Torque", "N*m"),
    "u_dc": ("InvSt_DcVoltage", "V"),
    "i_dc": ("InvSt_DcCurrent", "A"),
    "i_lh_pist": ("ValveSt_LhPistCurrent", "A"),
    "i_lh_rod": ("ValveSt_LhRodCurrent", "A"),
    "diff_pist": ("ValveSt_DiffPistFb", "-"),
    "diff_rod": ("ValveSt_DiffRodFb", "-"),
    "inverter_state": ("InvSt_State", "-"),
    "cmd_speed": ("InvCmd_SpeedReq", "rad/s"),
    "cmd_enable": ("InvCmd_Enable", "-"),
    "cmd_i_lh_pist": ("ValveCmd_LhPist", "A"),
    "cmd_i_lh_rod": ("ValveCmd_LhRod", "A"),
    "cmd_diff_pist": ("ValveCmd_DiffPist", "-"),
    "cmd_diff_rod": ("ValveCmd_DiffRod", "-"),
    "ctrl_quadrant": ("CtrlSt_Quadrant", "-"),
    "ctrl_hold": ("CtrlSt_Hold", "-"),
    "ctrl_phase": ("CtrlSt_SyncPhase", "-"),
    "v_req": ("MotReq_Velocity", "m/s"),
    "f_set": ("RigForce_Force", "N"),
}
ROW_MESSAGE = "SENS_Motion"


def decode_frames(frames: Iterable[can.Message], codec: Codec | None = None,
                  source: str = "<frames>") -> dict[str, np.ndarray]:
    """Per-period channels (plus ``t`` [s]) from frames in bus order."""
    codec = codec if codec is not None else Codec()
    latest: dict[str, float] = {}
    rows: list[list[float]] = []
    times: list[float] = []
    names = list(CHANNELS)
    row_id = codec.message(ROW_MESSAGE).frame_id
    for k, msg in enumerate(frames):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        try:
            _, values = codec.decode(msg.arbitration_id, msg.data)
        except ProtocolError as exc:
            if "expected a message of the DBC" in str(exc):
                continue  # a frame of another node on the same bus
            raise RecordingError(f"{source}: frame {k + 1} (ID 0x{msg.arbitration_id:03X}): "
                                 f"{exc}") from None
        latest.update({n: float(v) for n, v in values.items()})
        if msg.arbitration_id == row_id:
            rows.append([latest.get(CHANNELS[n][0], np.nan) for n in names])
            times.append(float(msg.timestamp))
    if not rows:
        raise RecordingError(f"{source}: expected {ROW_MESSAGE} frames, but got none")
    table = np.array(rows)
    out = {n: table[:, i] for i, n in enumerate(names)}
    out["t"] = np.array(times) - times[0]
    return out


def load_can_recording(path: str | os.PathLike[str]) -> Recording:
    """A CAN log (.blf, .asc, .log, .mf4) as a :class:`hil.recordings.Recording` of the rig."""
    from hil.recorder import read_log

    frames = read_log(path)
    ch = decode_frames(frames, source=str(path))
    units = {n: u for n, (_, u) in CHANNELS.items()}
    units["t"] = "s"
    keep = {n: a for n, a in ch.items() if not np.isnan(a).all()}
    return Recording.from_arrays(keep, {n: units[n] for n in keep}, source=str(path))
