"""``python -m hil rig --live``: the simulated rig's true signals streamed to Foxglove.

After each period the rig process hands (period, time [s], state, algebraic values,
command) to a :class:`~eha_ctrl.observe.LiveQueue` -- copies, the plant's arrays change
in place -- and :class:`~eha_ctrl.live.LiveStream` publishes them on :data:`TOPIC` in a
thread of its own (docs/live.md). Fields and units: :data:`RIG_SIGNALS`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from eha_ctrl.observe import LiveQueue
from firmware_model import slots as L

__all__ = ["DEFAULT_RIG_PORT", "RIG_SIGNALS", "TOPIC", "RigLive", "RigObservation",
           "add_rig_live_arguments", "rig_sample"]

TOPIC = "/eha/rig"
DEFAULT_RIG_PORT = 8766
BAR = 1e5  # [Pa]

#: name -> (unit, meaning) of a rig sample
RIG_SIGNALS: dict[str, tuple[str, str]] = {
    "period": ("-", "rig period number (0 = first)"),
    "t": ("s", "simulated time at the end of the period"),
    "x": ("m", "true rod position"),
    "v": ("m/s", "true rod velocity"),
    "omega": ("rad/s", "true motor speed"),
    "p_pist": ("bar", "true piston chamber pressure"),
    "p_rod": ("bar", "true rod chamber pressure"),
    "p_a": ("bar", "true pump port A pressure"),
    "p_b": ("bar", "true pump port B pressure"),
    "p_acc": ("bar", "true accumulator pressure"),
    "f_load": ("N", "load-cell force (+ = the rig pulls the rod out)"),
    "f_cyl": ("N", "hydraulic force of the cylinder"),
    "cmd_speed": ("rad/s", "motor speed command the rig received"),
    "cmd_i_lh_pist": ("A", "LH_pist current command received"),
    "cmd_i_lh_rod": ("A", "LH_rod current command received"),
    "cmd_force": ("N", "rig force set-point received"),
}


class RigObservation(NamedTuple):
    """One rig period (copies of the plant's arrays)."""

    period: int
    t: float  # [s]
    y: np.ndarray  # state (firmware_model.slots)
    alg: np.ndarray  # algebraic values
    cmd: np.ndarray  # command


def rig_sample(obs: RigObservation, drops: int = 0) -> tuple[float, dict[str, Any]]:
    """(time [s], sample) of one rig observation (fields: :data:`RIG_SIGNALS`)."""
    y, a, c = obs.y, obs.alg, obs.cmd
    return obs.t, {
        "period": obs.period, "t": obs.t, "x": float(y[L.X]), "v": float(y[L.V]),
        "omega": float(y[L.OMEGA]),
        "p_pist": float(a[L.A_P_PIST]) / BAR, "p_rod": float(a[L.A_P_ROD]) / BAR,
        "p_a": float(a[L.A_P_A]) / BAR, "p_b": float(a[L.A_P_B]) / BAR,
        "p_acc": float(a[L.A_P_LP]) / BAR, "f_load": float(a[L.A_F_LC]),
        "f_cyl": float(a[L.A_F_CYL]), "cmd_speed": float(c[L.C_SPEED]),
        "cmd_i_lh_pist": float(c[L.C_I_LHP]), "cmd_i_lh_rod": float(c[L.C_I_LHR]),
        "cmd_force": float(c[L.C_FORCE]), "live_drops": drops,
    }


def _schema() -> dict[str, Any]:
    props = {k: {"type": "number", "description": f"{d} [{u}]"}
             for k, (u, d) in RIG_SIGNALS.items()}
    props["live_drops"] = {"type": "number", "description": "rig periods dropped [-]"}
    return {"type": "object", "title": "hil.RigSample", "properties": props}


def add_rig_live_arguments(ap: argparse.ArgumentParser) -> None:
    """``--live``, ``--live-port`` (default 8766), ``--live-mcap`` of the rig."""
    ap.add_argument("--live", action="store_true",
                    help="stream the rig's true signals to Foxglove (extra 'live')")
    ap.add_argument("--live-port", type=int, default=DEFAULT_RIG_PORT,
                    help="--live: WebSocket port (0: any free one; default 8766)")
    ap.add_argument("--live-mcap", type=Path, help="--live: also write the stream to this MCAP")


class RigLive:
    """The rig process's observer (``proc.observer``) and its stream."""

    def __init__(self, port: int | None, mcap: Path | None, maxsize: int = 4096) -> None:
        from eha_ctrl.live import LiveStream, require_foxglove

        require_foxglove()
        self.queue = LiveQueue(maxsize)
        self.stream = LiveStream(self.queue, port=port, mcap=mcap, name="python -m hil rig",
                                 topic=TOPIC, schema=_schema(), sample=rig_sample)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RigLive | None:
        """From the rig's flags; None without ``--live``."""
        return cls(args.live_port, args.live_mcap) if args.live else None

    def __call__(self, period: int, t: float, y: np.ndarray, alg: np.ndarray,
                 cmd: np.ndarray) -> None:
        self.queue.put(RigObservation(period, t, y.copy(), alg.copy(), cmd.copy()))

    def start(self) -> None:
        self.stream.start()

    def stop(self) -> None:
        self.stream.stop()
