"""The controller daemon killed with SIGKILL under load: the drives' own timeouts hold it.

Real processes on a real bus: the simulated rig (``python -m hil rig``, real time) and the
daemon (``python -m eha_ctrl.cli run``); this process is the host. The rig holds 45 kN on
the rod while the actuator extends at 20 mm/s; the daemon is killed with SIGKILL (no
chance to send HOLD); the host keeps watching the bus for 5 s of rig time, restarts the
daemon, resets and asks for motion again. Time is counted in rig periods (one
``SENS_Motion`` frame each), never on the wall clock.

    python -m hil.faults.kill --interface socketcan --channel vcan0
    python -m hil.faults.kill --netns        # udp_multicast in a private network namespace

The last line printed is JSON: ``timeout_periods`` (last command on the bus -> inverter in
timeout stop), ``drift_mm`` (largest rod excursion over 5 s from the drives' stop [mm]),
``recovered`` and the raw counts.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import asdict, dataclass, field
from typing import IO

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.types import Request
from hil.harness.processes import DAEMON_READY, RIG_READY, await_ready, spawn

NETNS_SETUP = ("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo")
FORCE = -45e3  # [N]
V_MOVE = 0.02  # [m/s]


@dataclass
class KillResult:
    interface: str
    timeout_periods: int | None = None  # last command seen -> first INV_Status state 2
    drift_mm: float = float("nan")  # max |x - x(kill)| over 5 s of rig periods [mm]
    stop_mm: float = float("nan")  # kill -> drives stopped (the last command runs on) [mm]
    resets_before: int = 0  # reset pulses the host sent before the kill
    resets: int = 0  # reset pulses the host sent after the restart
    moved_before_mm: float = 0.0
    moved_after_mm: float = 0.0  # after restart + reset [mm]
    hold_after_reset: bool | None = None  # HOLD again at the end (stale inputs if starved)
    recovered: bool = False
    periods: int = 0
    log: list[str] = field(default_factory=list)


def rig_loop(proc: object, bus: can.BusABC) -> None:
    """Real-time loop of a ``RigProcess`` that reads late frames before it steps."""
    import time

    period = proc.plant.period  # type: ignore[attr-defined]
    stop = proc.stop_event  # type: ignore[attr-defined]
    due = time.monotonic() + period
    while not stop.is_set():
        while True:
            left = due - time.monotonic()
            msg = bus.recv(timeout=max(0.0, left))
            if msg is not None:
                proc.nodes.on_frame(msg)  # type: ignore[attr-defined]
            elif left <= 0:
                break
        if time.monotonic() - due > period:
            proc.stats.overruns += 1  # type: ignore[attr-defined]
        proc._step_and_publish()  # type: ignore[attr-defined]
        due += period


def serve_rig(interface: str, channel: str, x0: float, force0: float,
              lockstep: bool = False) -> int:
    """The simulated rig in real time (``lockstep``: one period per HOST_Sync); frames that
    arrived while it was late are read before the period is stepped
    (``RigProcess.run_realtime`` skips reading when late, so on a loaded machine its
    drives see no commands and time out)."""

    from eha_ctrl.io.bus import open_bus
    from hil.harness.rig_process import RigProcess
    from hil.plant import InitialConditions, Plant
    from hil.plant.params import load_rig

    rig = load_rig()
    plant = Plant(rig, initial=InitialConditions(x0=x0, force0=force0))
    bus = open_bus(interface, channel, fd=True)
    proc = RigProcess(bus, plant)
    signal.signal(signal.SIGTERM, lambda *_: proc.stop_event.set())
    plant.step(proc.nodes.command())  # compiled code loaded before "ready"
    print(RIG_READY, flush=True)
    try:
        if lockstep:
            proc.run_lockstep()
        else:
            rig_loop(proc, bus)
    finally:
        bus.shutdown()
    return 0


def _spawn(args: list[str], ready: str, err: int | IO[str] = subprocess.DEVNULL
           ) -> subprocess.Popen[str]:
    """``python ARGS`` started and ready (its stderr to ``err``, by default discarded)."""
    p = spawn(args, stderr=err)
    await_ready(p, ready, " ".join(args[:3]), None if isinstance(err, int) else err)
    return p


class _Host:
    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.codec = Codec()
        self.tx = Transmitter(bus, self.codec)
        ids = {n: self.codec.message(n).frame_id for n in
               ("SENS_Motion", "INV_Status", "CTRL_InverterCmd", "CTRL_Status")}
        self.id_motion, self.id_inv = ids["SENS_Motion"], ids["INV_Status"]
        self.id_cmd, self.id_status = ids["CTRL_InverterCmd"], ids["CTRL_Status"]
        self.k = 0  # rig periods seen
        self.x = float("nan")
        self.inv_state = -1
        self.last_cmd_k = -1
        self.hold: bool | None = None
        self.lockstep = False  # send SYNC every period and wait for the answers
        self.expect_cmd = False  # lockstep: also wait for the controller's command

    def request(self, v: float, reset: bool) -> None:
        self.tx.send(MOTION_REQ, motion_request_signals(Request(v=v, reset=reset)))
        self.tx.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": FORCE})

    def run(self, periods: int, v: float, reset_periods: int = 0,
            on_period: object = None) -> None:
        """Watch ``periods`` rig periods, sending the request every 2 periods (lockstep:
        request and SYNC every period, then wait for the rig and the controller)."""
        if self.lockstep:
            _host_lockstep(self, periods, v, reset_periods, on_period)
            return
        end = self.k + periods
        reset_until = self.k + reset_periods
        self.request(v, reset_periods > 0)
        while self.k < end:
            msg = self.bus.recv(timeout=2.0)
            if msg is None:
                raise RuntimeError(f"no frame for 2 s at rig period {self.k}")
            if _feed(self, msg):
                self.k += 1
                if callable(on_period):
                    on_period(self)
                if self.k % 2 == 0:
                    self.request(v, self.k < reset_until)


AGE_LIMIT = 0.03  # [s] input age limits of the daemon in the process variant


def relaxed_params(path: str) -> str:
    """The shipped controller parameters with every input age limit set to AGE_LIMIT.

    Three Python processes at 1 kHz on a loaded machine without real-time scheduling miss
    5 ms now and then; the reference limits would hold the actuator on stale inputs before
    the kill is ever reached. The kill, the drive timeouts and the reset do not depend on
    these limits (the in-process matrix runs with the reference ones).
    """
    import re

    from eha_ctrl.params import default_params_path, load_params

    text = default_params_path().read_text()
    text = re.sub(r"^(age_(pressure|position|drive|valves)\s*=\s*)[0-9.eE+-]+",
                  lambda m: f"{m.group(1)}{AGE_LIMIT}", text, flags=re.M)
    with open(path, "w") as fh:
        fh.write(text)
    load_params(path)  # validated before the daemon sees it
    return path


class _Processes:
    """Rig and daemon as processes; the kill is SIGKILL. In real time the daemon runs with
    :func:`relaxed_params`; in ``lockstep`` (host SYNC every period) with the reference
    parameters."""

    def __init__(self, interface: str, channel: str, lockstep: bool = False) -> None:
        import tempfile

        self.dir = tempfile.mkdtemp(prefix="eha-kill-")
        self.common = ["--interface", interface, "--channel", channel]
        if lockstep:
            self.daemon_args = [*self.common, "--lockstep"]
        else:
            params = relaxed_params(os.path.join(self.dir, "controller.toml"))
            self.daemon_args = [*self.common, "--params", params]
        self.errlog = tempfile.TemporaryFile("w+")
        self.rig = _spawn(["-m", "hil.faults.kill", "--serve-rig", *self.common,
                           *(["--lockstep"] if lockstep else [])], RIG_READY)
        self.ctl: subprocess.Popen[str] | None = None

    def start_controller(self) -> None:
        self.ctl = _spawn(["-m", "eha_ctrl.cli", "run", *self.daemon_args], DAEMON_READY,
                          self.errlog)

    def kill_controller(self) -> None:
        assert self.ctl is not None
        self.ctl.send_signal(signal.SIGKILL)
        self.ctl.wait(timeout=10)

    def log(self) -> list[str]:
        self.errlog.seek(0)
        return [ln.rstrip() for ln in self.errlog.readlines()
                if " hold" in ln or "reset" in ln or "stopped" in ln][-12:]

    def close(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
        for p in (self.ctl, self.rig):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()


class _Threads:
    """Rig and controller as threads of this process on python-can ``virtual``, in
    lockstep (the host sends SYNC; threads at 1 kHz real time starve each other on the
    GIL). The "kill" stops the controller's loop between two frames without sending
    HOLD: a stand-in for SIGKILL (a thread cannot be killed; it just stops sending)."""

    def __init__(self, interface: str, channel: str) -> None:
        import threading

        from hil.harness.rig_process import RigProcess
        from hil.plant import InitialConditions, Plant
        from hil.plant.params import load_rig

        self.interface, self.channel = interface, channel
        self.threading = threading
        self.rig_bus = can.Bus(interface=interface, channel=channel, fd=True)
        plant = Plant(load_rig(), initial=InitialConditions(x0=0.15, force0=FORCE))
        self.rig = RigProcess(self.rig_bus, plant)
        plant.step(self.rig.nodes.command())
        self.rig_thread = threading.Thread(target=self.rig.run_lockstep, daemon=True)
        self.rig_thread.start()
        self.loop: object = None
        self.events: list[str] = []

    def start_controller(self) -> None:
        from eha_ctrl.controller import Controller
        from eha_ctrl.loop import BusIO, ControlLoop
        from eha_ctrl.types import Command, Sensors, Status

        ctl = Controller()
        state = [ctl.initial_state()]
        events = self.events

        def step(sensors: Sensors, request: Request, t: float) -> tuple[Command, Status]:
            state[0], cmd, status, ev = ctl.step(state[0], sensors, request)
            events.extend(f"{e.kind} {e.detail}" for e in ev)
            return cmd, status

        bus = can.Bus(interface=self.interface, channel=self.channel, fd=True)
        loop = ControlLoop(BusIO(bus), step)
        self.loop, self.ctl_bus = loop, bus
        self.ctl_thread = self.threading.Thread(target=loop.run_lockstep, daemon=True)
        self.ctl_thread.start()

    def kill_controller(self) -> None:
        self.loop.stop_event.set()  # type: ignore[attr-defined]
        self.ctl_thread.join(timeout=10)
        self.ctl_bus.shutdown()

    def log(self) -> list[str]:
        return self.events[-12:]

    def close(self) -> None:
        if self.loop is not None and self.ctl_thread.is_alive():
            self.kill_controller()
        self.rig.stop_event.set()
        self.rig_thread.join(timeout=10)
        self.rig_bus.shutdown()


def _feed(host: _Host, msg: can.Message) -> bool:
    """Take one frame; True if it was the rig's SENS_Motion (one rig period)."""
    fid = msg.arbitration_id
    if fid == host.id_cmd:
        host.last_cmd_k = host.k
    elif fid == host.id_inv:
        host.inv_state = int(host.codec.decode(fid, msg.data)[1]["InvSt_State"])
    elif fid == host.id_status:
        host.hold = bool(host.codec.decode(fid, msg.data)[1]["CtrlSt_Hold"])
    elif fid == host.id_motion:
        host.x = float(host.codec.decode(fid, msg.data)[1]["Motion_RodPosition"])
        return True
    return False


def _host_lockstep(self: _Host, periods: int, v: float, reset_periods: int,
                   on_period: object) -> None:
    for i in range(periods):
        self.request(v, i < reset_periods)
        self.tx.send("HOST_Sync", {"Sync_Counter": self.k})
        got_rig, got_cmd = False, not self.expect_cmd
        while not (got_rig and got_cmd):
            msg = self.bus.recv(timeout=5.0)
            if msg is None:
                raise RuntimeError(f"lockstep: no answer for 5 s at rig period {self.k}")
            got_cmd = got_cmd or msg.arbitration_id == self.id_cmd
            got_rig = _feed(self, msg) or got_rig
        self.k += 1
        if callable(on_period):
            on_period(self)


def _reset_and_move(host: _Host, tries: int = 5) -> tuple[int, float]:
    """Reset, then ask for V_MOVE for 350 periods; again (up to ``tries``) while HOLD
    comes back before the rod moved 2 mm. Returns (resets sent, last move [mm])."""
    moved = 0.0
    for n in range(1, tries + 1):
        host.run(50, V_MOVE, reset_periods=50)
        x0 = host.x
        host.run(350, V_MOVE)
        moved = (host.x - x0) * 1e3
        if host.hold is False and moved > 2.0:
            return n, moved
    return tries, moved


def run_kill(interface: str, channel: str, *, threads: bool = False,
             lockstep: bool = False) -> KillResult:
    """The whole sequence of the module doc on ``interface``/``channel`` (``threads``:
    rig and controller as threads, see :class:`_Threads`, always in lockstep;
    ``lockstep``: processes that step on the host's SYNC instead of in real time)."""
    lockstep = lockstep or threads
    res = KillResult(interface + (" (threads)" if threads else "")
                     + (" (lockstep)" if lockstep and not threads else ""))
    parts = _Threads(interface, channel) if threads else _Processes(interface, channel,
                                                                     lockstep)
    bus = can.Bus(interface=interface, channel=channel, fd=True)
    try:
        host = _Host(bus)
        host.lockstep = lockstep
        host.run(50, 0.0)
        parts.start_controller()
        host.expect_cmd = lockstep
        host.run(100, 0.0)
        # the daemon starts in HOLD (inputs absent); a starved host may hold again on
        # stale inputs: the host resets until the actuator has moved (at most 5 times)
        res.resets_before, res.moved_before_mm = _reset_and_move(host)
        parts.kill_controller()
        host.expect_cmd = False
        k_kill, x_kill = host.k, host.x
        res.log.append(f"SIGKILL at rig period {k_kill}, x = {x_kill * 1e3:.2f} mm")
        first_stop: list[tuple[int, float]] = []
        excursion = [0.0]

        def watch(h: _Host) -> None:
            if not first_stop and h.inv_state == 2:
                first_stop.append((h.k, h.x))
            if first_stop and h.k < first_stop[0][0] + 5000:
                excursion[0] = max(excursion[0], abs(h.x - first_stop[0][1]))

        host.run(5100, V_MOVE, on_period=watch)
        res.drift_mm = excursion[0] * 1e3
        if first_stop:
            res.stop_mm = (first_stop[0][1] - x_kill) * 1e3
        if first_stop and host.last_cmd_k >= 0:
            res.timeout_periods = first_stop[0][0] - host.last_cmd_k
        parts.start_controller()
        host.expect_cmd = lockstep
        host.run(100, V_MOVE)
        res.resets, res.moved_after_mm = _reset_and_move(host)
        res.hold_after_reset = host.hold
        res.recovered = res.moved_after_mm > 2.0 and host.hold is False
        res.periods = host.k
    finally:
        res.log += parts.log()
        bus.shutdown()
        parts.close()
    return res


def in_netns(extra: list[str]) -> tuple[int, str]:
    """Run this module on udp_multicast inside a private network namespace (root only)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        return 77, "needs root, unshare and ip for a private network namespace"
    from can.interfaces.udp_multicast import UdpMulticastBus

    inner = " ".join([sys.executable, "-m", "hil.faults.kill", "--interface", "udp_multicast",
                      "--channel", UdpMulticastBus.DEFAULT_GROUP_IPv4, *extra])
    p = subprocess.run(["unshare", "-n", "sh", "-c", f"{NETNS_SETUP} && exec {inner}"],
                       capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout + p.stderr[-2000:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hil.faults.kill",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--interface", default="socketcan")
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--netns", action="store_true",
                    help="udp_multicast inside a private network namespace")
    ap.add_argument("--threads", action="store_true",
                    help="rig and controller as threads (python-can virtual only)")
    ap.add_argument("--lockstep", action="store_true",
                    help="processes step on the host's SYNC (no wall clock)")
    ap.add_argument("--serve-rig", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.serve_rig:
        return serve_rig(args.interface, args.channel, 0.15, FORCE, args.lockstep)
    if args.netns:
        rc, out = in_netns(["--lockstep"] if args.lockstep else [])
        print(out, end="")
        return rc
    res = run_kill(args.interface, args.channel, threads=args.threads,
                   lockstep=args.lockstep)
    print(json.dumps(asdict(res)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
