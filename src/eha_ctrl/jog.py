"""``eha-ctrl jog``: move the actuator by hand over the host's motion request.

    eha-ctrl jog --interface socketcan --channel vcan0 --velocity 0.05 --for 2
    eha-ctrl jog --channel can0 --position 0.12 --for 5
    eha-ctrl jog --channel can0 --reset
    eha-ctrl jog --channel can0                      interactive (keys below)

Every frame is built by :class:`eha_ctrl.io.host.HostSender` (E2E counter and CRC) and
sent at ``HOST_MotionReq``'s cycle time from the DBC (``GenMsgCycleTime``, 10 ms). On
exit -- the end of ``--for``, ``q``, Ctrl-C or SIGTERM -- a zero-velocity request is sent.

Interactive keys (:func:`on_key`, a pure function of key -> request): up/down arrow (or
``+``/``-``) one velocity step faster/slower (``--step``, clamped to ``--max-velocity``),
space stop, ``r`` reset (HOLD left if no cause is active; also stops), ``q`` quit.

>>> st, quit = on_key(JogState(), "up", step=0.01, v_max=0.1)
>>> st.v, quit
(0.01, False)
>>> on_key(st, " ", step=0.01, v_max=0.1)[0].v
0.0
>>> on_key(st, "q", step=0.01, v_max=0.1)[1]
True
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import can

from eha_ctrl.errors import EhaError
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import MOTION_REQ, HostSender
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Request

__all__ = ["RESET_FRAMES", "JogState", "Jogger", "decode_keys", "jog_main", "on_key",
           "request_of"]

#: frames a reset request is held for (the supervisor leaves HOLD while it sees it)
RESET_FRAMES = 5


class JogState(NamedTuple):
    """What the operator asks: velocity [m/s], position [m] (NaN: velocity mode), reset
    frames still to send [-]."""

    v: float = 0.0
    x_ref: float = math.nan
    reset: int = 0


#: at rest: zero velocity, velocity mode, no reset
REST = JogState()


def on_key(state: JogState, key: str, *, step: float, v_max: float,
           reset_frames: int = RESET_FRAMES) -> tuple[JogState, bool]:
    """(new state, quit) after ``key``: "up"/"+", "down"/"-", " " (stop), "r", "q";
    any other key changes nothing. ``step``, ``v_max`` [m/s]; ``reset_frames``: how many
    frames "r" holds the reset for."""
    if key in ("up", "+"):
        return JogState(v=round(min(v_max, state.v + step), 9)), False
    if key in ("down", "-"):
        return JogState(v=round(max(-v_max, state.v - step), 9)), False
    if key == " ":
        return JogState(), False
    if key == "r":
        return JogState(reset=reset_frames), False
    if key in ("q", "\x03", "\x04"):  # q, Ctrl-C and Ctrl-D in raw mode
        return JogState(), True
    return state, False


def request_of(state: JogState) -> Request:
    """The motion request of ``state``."""
    return Request(v=state.v, x_ref=state.x_ref, reset=state.reset > 0)


def decode_keys(data: str) -> list[str]:
    """Key names of terminal input: arrow escape sequences -> "up"/"down"/"left"/"right",
    every other character itself."""
    arrows = {"A": "up", "B": "down", "C": "right", "D": "left"}
    out: list[str] = []
    i = 0
    while i < len(data):
        if data.startswith(("\x1b[", "\x1bO"), i) and i + 2 < len(data):
            out.append(arrows.get(data[i + 2], data[i:i + 3]))
            i += 3
        else:
            out.append(data[i])
            i += 1
    return out


class Jogger:
    """Sends motion requests at the DBC's cycle time on ``bus`` (anything with ``send``)."""

    def __init__(self, bus: Any, codec: Codec | None = None, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        codec = codec if codec is not None else Codec()
        self.sender = HostSender(Transmitter(bus, codec))
        ms = codec.message(MOTION_REQ).cycle_time
        if not ms:
            raise EhaError(f"{MOTION_REQ}: expected a GenMsgCycleTime in the DBC, but got "
                           f"{ms!r}")
        self.cycle = ms / 1000.0  # [s]
        self.clock = clock
        self.sleep = sleep
        self.sent = 0

    def send(self, state: JogState) -> tuple[can.Message, JogState]:
        """Send ``state``'s request once; the state for the next frame (reset counted)."""
        msg = self.sender.send(request_of(state))
        self.sent += 1
        return msg, state._replace(reset=max(0, state.reset - 1))

    def run(self, next_state: Callable[[JogState], tuple[JogState, bool]],
            state: JogState = REST, duration: float | None = None,
            stop: Callable[[], bool] = lambda: False) -> JogState:
        """Send every cycle against absolute deadlines until ``duration`` [s], ``stop()``
        or ``next_state`` says quit; ``next_state(state) -> (state, quit)`` is asked
        before each frame (e.g. for keys). Ends with :meth:`stop_request`."""
        t0 = self.clock()
        due = t0
        try:
            while not stop():
                state, quit_ = next_state(state)
                if quit_:
                    break
                _, state = self.send(state)
                due += self.cycle
                if duration is not None and due - t0 > duration + 1e-9:
                    break
                wait = due - self.clock()
                if wait > 0.0:
                    self.sleep(wait)
        finally:
            self.stop_request()
        return state

    def stop_request(self) -> None:
        """A zero-velocity request (velocity mode), the last frame of every jog."""
        self.sender.send(Request(v=0.0))
        self.sent += 1


@contextmanager
def raw_terminal() -> Iterator[Callable[[], list[str]]]:
    """Stdin in cbreak mode; yields a poll of the keys typed since the last call."""
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    tty.setcbreak(fd)

    def poll() -> list[str]:
        data = ""
        while select.select([fd], [], [], 0.0)[0]:
            chunk = os.read(fd, 64).decode("utf-8", "replace")
            if not chunk:
                break
            data += chunk
        return decode_keys(data)

    try:
        yield poll
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def _interactive(jog: Jogger, args: argparse.Namespace, stop: Callable[[], bool]) -> None:
    if not sys.stdin.isatty():
        raise EhaError("jog: expected a terminal for the interactive mode (or --velocity, "
                       "--position, --reset), but got no tty on stdin")
    print("jog: up/down velocity step, space stop, r reset, q quit", file=sys.stderr)
    with raw_terminal() as poll:
        def keys(state: JogState) -> tuple[JogState, bool]:
            for k in poll():
                new, quit_ = on_key(state, k, step=args.step, v_max=args.max_velocity,
                                    reset_frames=args.reset_frames)
                if quit_:
                    return new, True
                if new != state:
                    print(f"jog: v = {new.v:+.3f} m/s{'  reset' if new.reset else ''}",
                          file=sys.stderr)
                state = new
            return state, False

        jog.run(keys, stop=stop)


def add_parser(sub: Any) -> None:
    """The ``jog`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("jog", help="velocity or position requests by hand")
    p.add_argument("--interface", default="socketcan", help="python-can interface")
    p.add_argument("--channel", default="can0", help="bus channel")
    p.add_argument("--velocity", type=float, help="velocity request [m/s]")
    p.add_argument("--position", type=float, help="position request [m]")
    p.add_argument("--reset", action="store_true", help="send a reset request")
    p.add_argument("--reset-frames", type=int, default=RESET_FRAMES,
                   help=f"frames a reset is held for (default {RESET_FRAMES}, at 10 ms each)")
    p.add_argument("--for", dest="duration", type=float,
                   help="send for this long [s] (default: 1 with --velocity/--position)")
    p.add_argument("--step", type=float, default=0.01, help="interactive velocity step [m/s]")
    p.add_argument("--max-velocity", type=float, default=0.1,
                   help="interactive velocity bound [m/s]")


def _check(args: argparse.Namespace) -> None:
    for name, v, lo, hi in (("--velocity", args.velocity, -1.0, 1.0),
                            ("--step", args.step, 1e-4, 0.5),
                            ("--max-velocity", args.max_velocity, 1e-3, 1.0)):
        if v is not None and not lo <= v <= hi:
            raise EhaError(f"{name} [m/s]: expected {lo} <= value <= {hi}, but got {v}")
    if not 1 <= args.reset_frames <= 1000:
        raise EhaError(f"--reset-frames [-]: expected 1 <= value <= 1000, but got "
                       f"{args.reset_frames}")
    if args.position is not None and not 0.0 <= args.position <= 10.0:
        raise EhaError(f"--position [m]: expected 0 <= value <= 10, but got {args.position}")
    if args.duration is not None and not 0.0 < args.duration <= 3600.0:
        raise EhaError(f"--for [s]: expected 0 < value <= 3600, but got {args.duration}")


def jog_main(args: argparse.Namespace, bus: Any = None) -> int:
    """``eha-ctrl jog``; ``bus``: an open bus to use instead of ``--interface/--channel``."""
    _check(args)
    own = bus is None
    if own:
        from eha_ctrl.io.bus import open_bus

        bus = open_bus(args.interface, args.channel, fd=True)
    stopped = [False]

    def _stop(signum: int, frame: object) -> None:
        stopped[0] = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        jog = Jogger(bus)
        if args.velocity is None and args.position is None and not args.reset:
            _interactive(jog, args, lambda: stopped[0])
        else:
            state = JogState(v=args.velocity or 0.0,
                             x_ref=math.nan if args.position is None else args.position,
                             reset=args.reset_frames if args.reset else 0)
            default = args.reset_frames * jog.cycle if (args.reset and args.velocity is None
                                                   and args.position is None) else 1.0
            jog.run(lambda s: (s, False), state,
                    duration=args.duration if args.duration is not None else default,
                    stop=lambda: stopped[0])
        print(f"jog: sent {jog.sent} requests, the last at zero velocity", file=sys.stderr)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if own:
            bus.shutdown()
    return 0
