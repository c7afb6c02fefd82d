"""Firmware model of a vendor valve driver that speaks its own DBC (e.g. J1939-style).

The device is described by the same mapping file the controller uses
(:func:`eha_ctrl.drives.mapping.load_mapping`): which vendor signal drives which valve and
in which unit. It takes the command message(s) (the alive counter must advance by one, a
repeated or jumping counter drops the frame and is counted), quantises the current
set-points to the signal's resolution, and tells the plant's valve driver what to do (the
plant's own command timeout de-energises the valves when commands stop). After each
period it sends its feedback messages at their cycle times: measured currents and Diff
feedback from the plant, and FMI 5 (open circuit) on an output whose coil fault the plant
reports.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import can
import numpy as np

from eha_ctrl.drives.mapping import ValveMapping, load_mapping
from firmware_model import slots as L

#: plant fault bit of each logical output
FAULT_BITS = {"i_lh_pist": L.FAULT_LHP_OPEN, "i_lh_rod": L.FAULT_LHR_OPEN,
              "diff_pist": L.FAULT_DP_OPEN, "diff_rod": L.FAULT_DR_OPEN}
FMI_OPEN = 5
MEAS = {"i_lh_pist": L.M_I_LHP, "i_lh_rod": L.M_I_LHR, "diff_pist": L.M_DIFF_PIST,
        "diff_rod": L.M_DIFF_ROD}
CMD = {"i_lh_pist": L.C_I_LHP, "i_lh_rod": L.C_I_LHR, "diff_pist": L.C_DIFF_PIST,
       "diff_rod": L.C_DIFF_ROD}


class MappedValveDriver:
    """The vendor valve driver on the rig (see module doc)."""

    name = "VALVE"

    def __init__(self, mapping: ValveMapping | str | Path, period: float = 1e-3) -> None:
        self.map = mapping if isinstance(mapping, ValveMapping) else load_mapping(
            mapping, period=period)
        self.period = period
        self._cmd_ids = {m.frame_id: m for m in self.map.messages.values()
                         if m.direction == "command"}
        self._msgs = {m.name: self.map.db.get_message_by_name(m.name)
                      for m in self.map.messages.values()}
        self.values: dict[str, float] = {k: 0.0 for k in CMD}
        self._fresh = False
        self._last_ctr: dict[str, int] = {}
        self._tx_ctr: dict[str, int] = {}
        self.periods = 0
        self.drops: Counter[str] = Counter()
        self.fault_override: dict[str, int] = {}  #: logical output -> FMI to report

    def on_frame(self, msg: can.Message) -> bool:
        spec = self._cmd_ids.get(msg.arbitration_id)
        if spec is None or msg.is_extended_id != spec.is_extended:
            return False
        m = self._msgs[spec.name]
        if len(msg.data) != m.length:
            self.drops["length"] += 1
            return True
        v: dict[str, Any] = dict(m.decode(bytes(msg.data), decode_choices=False,  # type: ignore[arg-type]
                                          scaling=True))
        if spec.counter:
            ctr = int(v[spec.counter])
            sig = m.get_signal_by_name(spec.counter)
            mod = int(sig.maximum if sig.maximum is not None else (1 << sig.length) - 1) + 1
            last = self._last_ctr.get(spec.name)
            self._last_ctr[spec.name] = ctr
            if last is not None and (ctr - last) % mod != 1:
                self.drops["repeat" if ctr == last else "jump"] += 1
                return True
        for key, sm in self.map.command.items():
            if sm.message != spec.name:
                continue
            raw = float(v[sm.signal])
            self.values[key] = raw * sm.factor if key.startswith("i_") else float(
                int(raw) == sm.on)
        self._fresh = True
        return True

    def apply(self, c: np.ndarray) -> None:
        for key, col in CMD.items():
            c[col] = self.values[key]
        c[L.C_VALID_VALVES] = 1.0 if self._fresh else 0.0
        self._fresh = False

    def frames(self, meas: np.ndarray) -> list[can.Message]:
        out = []
        fault_bits = int(meas[L.M_VALVE_FAULT])
        for spec in self.map.messages.values():
            if spec.direction != "feedback":
                continue
            every = max(1, round(spec.cycle_time / self.period))
            if self.periods % every:
                continue
            m = self._msgs[spec.name]
            values: dict[str, Any] = {s.name: 0 for s in m.signals}
            for key, sm in self.map.feedback.items():
                if sm.message != spec.name:
                    continue
                if key.startswith("i_"):
                    sig = m.get_signal_by_name(sm.signal)
                    x = max(0.0, float(meas[MEAS[key]])) / sm.factor
                    hi = float(sig.maximum) if sig.maximum is not None else x
                    values[sm.signal] = min(hi, round(x / float(sig.scale)) * float(sig.scale))
                else:
                    values[sm.signal] = sm.on if meas[MEAS[key]] > 0.5 else sm.off
            for i, f in enumerate(self.map.faults):
                if f.message != spec.name:
                    continue
                key = list(CMD)[i] if i < len(CMD) else ""
                fmi = self.fault_override.get(key, FMI_OPEN if key and fault_bits & FAULT_BITS[
                    key] else f.ok)
                values[f.signal] = fmi
            if spec.counter:
                sig = m.get_signal_by_name(spec.counter)
                top = int(sig.maximum if sig.maximum is not None else (1 << sig.length) - 1)
                c = self._tx_ctr.get(spec.name, -1) + 1
                self._tx_ctr[spec.name] = 0 if c > top else c
                values[spec.counter] = self._tx_ctr[spec.name]
            for s in m.signals:  # anything unmapped (e.g. supply voltage): a plausible value
                if s.name not in values:
                    values[s.name] = 0
                if s.unit == "V" and values[s.name] == 0:
                    values[s.name] = min(float(s.maximum or 24.0), 24.0)
            out.append(can.Message(arbitration_id=spec.frame_id,
                                   is_extended_id=spec.is_extended, is_fd=False,
                                   data=m.encode(values, scaling=True, padding=False,
                                                 strict=True)))
        self.periods += 1
        return out
