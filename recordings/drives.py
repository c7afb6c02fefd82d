"""A CAN recording of the rig, decoded through the DBC into per-period channels.

Every period the sensor node ends with ``SENS_Motion``; one row is emitted there,
holding the latest value of every signal (SI units, as the codec gives them) under
the rig's channel names (``firmware_model.slots.MEAS_NAMES``) plus the controller's
commands (``cmd_*``) and, where present, the controller status (``ctrl_*``); every other
signal of the DBC is kept as ``MESSAGE.SIGNAL`` (:func:`decode_table`). The rows go onto
the control period by the ``HOST_Sync`` counter where the log has SYNC frames
(:func:`load_can_recording`, the loader :func:`recordings.load` uses for CAN logs).

Frames of the real-drive protocols fill the same channels (:class:`DriveChannels`): the
CiA 402 inverter's TPDO1 (speed, torque, state from the statusword), TPDO2 (DC link
voltage and current) and RPDO1 (speed request, enable), and the mapped valve driver's
feedback and command messages (currents, Diff states). By default the shipped set-up is
decoded: the simulated inverter (``can_db/eds/eha_inverter.eds``, node 5, 0.1 rpm, DC
current at 0x2010) and the example valve driver (``can_db/vendor/valve_j1939.toml``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import can
import numpy as np

from eha_ctrl.errors import ProtocolError, RecordingError
from eha_ctrl.io.codec import Codec
from recordings.can import Decoder, UndecodableFrame, decoded_frames, iter_log
from recordings.core import Recording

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
    "ctrl_v_cmd": ("CtrlSt_VelocityCmd", "m/s"),
    "v_req": ("MotReq_Velocity", "m/s"),
    "f_set": ("RigForce_Force", "N"),
}
ROW_MESSAGE = "SENS_Motion"
#: the message name under which the decoder hands on a real-drive frame's channels
DRIVE_NAME = "<drive>"
#: the simulated inverter's manufacturer object of the DC link current [10 mA]
SIM_DC_CURRENT_OBJECT = 0x2010


class DriveChannels:
    """Decoder of the real-drive frames into the channels above (see module doc)."""

    def __init__(self, cia402: Any = None, mapping: str | Path | None = None,
                 period: float = 1e-3) -> None:
        """``cia402``: a :class:`eha_ctrl.drives.Cia402Config` (None: no CiA 402 frames);
        ``mapping``: a valve mapping TOML (None: no vendor frames)."""
        from eha_ctrl.drives.cia402_config import default_eds, pdo_layout
        from eha_ctrl.drives.cia402_power import feedback_state, power_state
        from eha_ctrl.units import RPM

        self._pdos: dict[int, list[tuple[Any, Callable[[int], dict[str, float]]]]] = {}
        if cia402 is not None:
            import canopen
            from canopen.objectdictionary import ODVariable

            od = canopen.import_od(str(cia402.eds or default_eds()), cia402.node_id)

            def var_of(index: int, sub: int = 0) -> ODVariable:
                obj = od[index]
                return obj if isinstance(obj, ODVariable) else obj[sub]

            rated = float(var_of(0x6076).default or 0) * 1e-3  # [N*m]
            w = cia402.velocity_unit * RPM
            conv: dict[int, Callable[[int], dict[str, float]]] = {
                0x6041: lambda v: {"inverter_state": float(feedback_state(power_state(v)))},
                0x606C: lambda v: {"speed": v * w},
                0x6077: lambda v: {"torque": v * 1e-3 * rated},
                0x6079: lambda v: {"u_dc": v * 1e-3},
                0x6040: lambda v: {"cmd_enable": float(v & 0x8F == 0x0F)},
                0x60FF: lambda v: {"cmd_speed": v * w},
            }
            if cia402.dc_current_object:
                conv[cia402.dc_current_object] = lambda v: {"i_dc": v * 0.01}
            for cob, _, _, _, entries in pdo_layout(cia402).values():
                row = []
                for e in entries:
                    index = e >> 16
                    row.append((var_of(index, (e >> 8) & 0xFF), conv.get(index, lambda v: {})))
                self._pdos[cob] = row
        self._vendor: dict[tuple[int, bool], tuple[Any, list[tuple[str, str, Any]]]] = {}
        if mapping is not None:
            from eha_ctrl.drives.mapping import load_mapping

            vm = load_mapping(mapping, period=period)
            for spec in vm.messages.values():
                sigs = [("cmd_" + k if spec.direction == "command" else k, sm.signal, sm)
                        for k, sm in (vm.command if spec.direction == "command"
                                      else vm.feedback).items() if sm.message == spec.name]
                self._vendor[(spec.frame_id, spec.is_extended)] = (
                    vm.db.get_message_by_name(spec.name), sigs)

    @classmethod
    def shipped(cls) -> DriveChannels:
        """The simulated inverter and the example valve driver (see module doc)."""
        from eha_ctrl.drives.cia402_config import Cia402Config
        from eha_ctrl.drives.mapped import example_mapping

        return cls(Cia402Config(dc_current_object=SIM_DC_CURRENT_OBJECT), example_mapping())

    def decode(self, msg: can.Message) -> dict[str, float] | None:
        """The channels a drive frame carries, or None if it is not one."""
        data = bytes(msg.data)
        if not msg.is_extended_id and msg.arbitration_id in self._pdos:
            out: dict[str, float] = {}
            off = 0
            for var, f in self._pdos[msg.arbitration_id]:
                n = len(var) // 8
                if off + n > len(data):
                    return None  # a shorter TPDO2 (no DC current): nothing of it is used
                out.update(f(int(var.decode_raw(data[off:off + n]))))
                off += n
            return out
        vendor = self._vendor.get((msg.arbitration_id, msg.is_extended_id))
        if vendor is None:
            return None
        m, sigs = vendor
        v = m.decode(data, decode_choices=False, scaling=True)
        out = {}
        for ch, sig, sm in sigs:
            x = float(v[sig])
            out[ch] = x * sm.factor if ch.endswith(("i_lh_pist", "i_lh_rod")) else float(
                int(x) == sm.on)
        return out


_SHIPPED: list[DriveChannels] = []


def shipped_drives() -> DriveChannels:
    """:meth:`DriveChannels.shipped`, built once."""
    if not _SHIPPED:
        _SHIPPED.append(DriveChannels.shipped())
    return _SHIPPED[0]


def _rig_decoder(codec: Codec, drives: DriveChannels) -> Decoder:
    """Frames of the rig's DBC by their signal names, real-drive frames (as the message
    name ``DRIVE_NAME``) by the DBC signal names of their channels."""
    own = {(m.frame_id, m.is_extended_frame) for m in codec.db.messages}

    def decode(msg: can.Message) -> tuple[str, Mapping[str, float]] | None:
        if (msg.arbitration_id, msg.is_extended_id) not in own:
            try:
                got = drives.decode(msg)
            except Exception as exc:  # cantools' or canopen's decoders on a malformed frame
                raise UndecodableFrame(f"expected a frame of the drive protocol, but got: "
                                       f"{type(exc).__name__}: {exc}") from None
            return None if got is None else (DRIVE_NAME, {CHANNELS[n][0]: x
                                                          for n, x in got.items()})
        try:
            name, values = codec.decode(msg.arbitration_id, msg.data)
        except ProtocolError as exc:
            if "expected a message of the DBC" in str(exc):
                return None  # a frame of another node on the same bus
            raise UndecodableFrame(str(exc)) from None
        return name, values

    return decode


def decode_frames(frames: Iterable[can.Message], codec: Codec | None = None,
                  source: str = "<frames>", drives: DriveChannels | None = None
                  ) -> dict[str, np.ndarray]:
    """Per-period channels (plus ``t`` [s]) from frames in bus order; ``drives``: the
    real-drive frames to decode (default: the shipped set-up, :func:`shipped_drives`)."""
    table = decode_table(frames, codec, source, drives)
    out = {n: table.columns[n] for n in CHANNELS}
    out["t"] = table.times - table.times[0]
    return out


class FrameTable:
    """Every own-DBC signal sampled at each ``SENS_Motion`` (see :func:`decode_table`).

    ``columns``: channel -> values, one per row (NaN before the signal's first frame):
    the rig's channels (:data:`CHANNELS`) under their names, every other signal of the DBC
    as ``MESSAGE.SIGNAL``; ``units`` their SI units; ``times`` the rows' receive times [s];
    ``syncs`` the ``HOST_Sync`` counter in force at each row (NaN before the first SYNC).
    """

    def __init__(self, columns: dict[str, np.ndarray], units: dict[str, str],
                 times: np.ndarray, syncs: np.ndarray) -> None:
        self.columns = columns
        self.units = units
        self.times = times
        self.syncs = syncs


def decode_table(frames: Iterable[can.Message], codec: Codec | None = None,
                 source: str = "<frames>", drives: DriveChannels | None = None) -> FrameTable:
    """The one decode loop of a rig's CAN log: a row at every ``SENS_Motion``, holding the
    latest value of every signal (own DBC and, through ``drives``, the real drives')."""
    codec = codec if codec is not None else Codec()
    drives = drives if drives is not None else shipped_drives()
    by_signal = {sig: n for n, (sig, _) in CHANNELS.items()}
    names: list[str] = list(CHANNELS)
    units = {n: u for n, (_, u) in CHANNELS.items()}
    index: dict[str, int] = {sig: i for i, (sig, _) in enumerate(CHANNELS.values())}
    for m in codec.db.messages:
        for s in m.signals:
            if s.name not in by_signal:
                index[s.name] = len(names)
                names.append(f"{m.name}.{s.name}")
                units[names[-1]] = codec.signals[s.name].unit
    latest = np.full(len(names), np.nan)
    rows: list[np.ndarray] = []
    times: list[float] = []
    syncs: list[float] = []
    sync = np.nan
    row_id = codec.message(ROW_MESSAGE).frame_id
    sync_id = codec.message("HOST_Sync").frame_id
    for msg, name, values in decoded_frames(frames, _rig_decoder(codec, drives), source):
        for n, v in values.items():
            latest[index[n]] = float(v)
        if name == DRIVE_NAME:
            continue
        if msg.arbitration_id == sync_id:
            sync = float(values["Sync_Counter"])
        elif msg.arbitration_id == row_id:
            rows.append(latest.copy())
            times.append(float(msg.timestamp))
            syncs.append(sync)
    if not rows:
        raise RecordingError(f"{source}: expected {ROW_MESSAGE} frames (ID 0x{row_id:03X}) "
                             f"of the project's DBC, but got none")
    table = np.array(rows)
    return FrameTable({n: table[:, i] for i, n in enumerate(names)}, units,
                      np.array(times), np.array(syncs))


#: the largest run of missing periods a recording may have before it is refused
MAX_GAP_PERIODS = 10_000


def control_period(codec: Codec | None = None) -> float:
    """The control period [s]: the DBC's cycle time of the row message (``SENS_Motion``)."""
    codec = codec if codec is not None else Codec()
    return float(codec.message(ROW_MESSAGE).cycle_time or 1) * 1e-3


def period_indices(syncs: np.ndarray, source: str) -> tuple[np.ndarray, np.ndarray]:
    """(rows kept, their period index from 0) of a :class:`FrameTable`.

    Without ``HOST_Sync`` frames in the log the k-th row is period k. With them each row
    belongs to the SYNC before it: rows before the first SYNC are left out, and of two rows
    in one period the later is kept. The 32-bit counter may wrap; a counter that goes back
    or jumps by more than :data:`MAX_GAP_PERIODS` raises RecordingError.
    """
    n = syncs.size
    if not np.isfinite(syncs).any():
        return np.arange(n), np.arange(n)
    rows = np.flatnonzero(np.isfinite(syncs))
    c = syncs[rows].astype(np.int64)
    d = np.diff(c)
    d = np.where(d < -(2**31), d + 2**32, d)
    bad = np.flatnonzero((d < 0) | (d > MAX_GAP_PERIODS))
    if bad.size:
        k = int(bad[0])
        raise RecordingError(
            f"{source}: HOST_Sync.Sync_Counter: expected one run with consecutive periods, "
            f"but got {int(c[k + 1])} after {int(c[k])} (row {int(rows[k + 1]) + 1} of "
            f"{ROW_MESSAGE})")
    idx = np.concatenate([[0], np.cumsum(d)])
    last = np.concatenate([idx[1:] != idx[:-1], [True]])
    return rows[last], idx[last]


def load_can_recording(path: str | os.PathLike[str], *, period: float | None = None,
                       drives: DriveChannels | None = None) -> Recording:
    """A CAN log (.blf, .asc, .log, .csv frame log, bus-logging .mf4) as a recording of the rig.

    The frames are decoded by :func:`decode_table` (the decoding of ``replay --bus``
    results): one row per period at ``SENS_Motion``, the rig's channels under their names
    (as the CSV of the same run names them), every other signal of the DBC as
    ``MESSAGE.SIGNAL``, all in SI units. The rows are put on the control period ``period``
    (default :func:`control_period`): row k at k*period, the period taken from the
    ``HOST_Sync`` counter where the log has SYNC frames (:func:`period_indices`); a
    missing period holds the previous one's values (counted in the constant
    ``missing_periods``). Samples before a signal's first frame take its first value; a
    signal never received is left out.
    """
    source = str(path)
    codec = Codec()
    table = decode_table(iter_log(path), codec, source, drives)
    dt = period if period is not None else control_period(codec)
    rows, idx = period_indices(table.syncs, source)
    grid = np.arange(int(idx[-1]) + 1)
    pos = np.searchsorted(idx, grid, side="right") - 1
    channels: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for name, col in table.columns.items():
        a = col[rows][pos]
        seen = np.flatnonzero(np.isfinite(a))
        if not seen.size:
            continue
        a[: seen[0]] = a[seen[0]]
        channels[name] = a
        units[name] = table.units[name]
    channels["t"] = grid * dt
    units["t"] = "s"
    return Recording.from_arrays(
        channels, units, source=source,
        constants={"period": dt, "missing_periods": float(grid.size - idx.size)},
        constant_units={"period": "s", "missing_periods": "-"})
