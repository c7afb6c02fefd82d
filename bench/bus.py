"""Bus I/O speed: decode cost, bus load, and reaction latency with a stand-in responder.

* ``decode_us_per_frame``: decode + SI conversion (``Codec.decode``), averaged over every DBC
  frame; ``rx_us_per_frame``: the whole receive path (E2E check, decode, range check, store);
  ``tx_us_per_frame``: the transmit path up to the bus (``Transmitter.frame``: encode, alive
  counter, CRC, the python-can message); ``*_cantools_us_per_frame``: the same encode and
  decode through cantools' ``Message.encode(strict=True)`` / ``Message.decode``, for
  comparison.
* ``bus_load_pct``: worst-case load of the default set-up from the DBC (eha_ctrl.io.busload).
* reaction latency: a sensor node sends SENS_Pressures; a responder receives it, stores it,
  runs a TRIVIAL STAND-IN step (valve current from one pressure; not the controller) and
  sends CTRL_ValveCmd. ``reaction_latency_*`` is measured in the responder, from recv()
  returning the sensor frame to send() returning for the command; ``round_trip_*`` at the
  sensor node, from sending the sensor frame to receiving the command.
  Measured on python-can ``virtual`` (threads, one process) and, with ``--udp``, on
  ``udp_multicast`` between two processes inside a private network namespace
  (``unshare -n``, loopback only; needs root; skipped otherwise).

* with ``--loop S``: the real thing for S seconds in real time: the controller daemon
  (``eha-ctrl run``, the composed controller at 1 kHz against absolute deadlines) and the
  rig process (plant + firmware models, real time) as two processes on ``udp_multicast``
  in a private network namespace, this process as the host sending motion requests.
  ``loop`` in the JSON holds the daemon's own figures: ``reaction_latency_p50/p99_us``
  (freshest pressure frame received -> command frames sent, measured in the daemon, over
  every step), the same over the steps on the period's complete set
  (``reaction_on_complete_set_*``: the daemon's own time) and at the input deadline
  (``reaction_at_deadline_p50_us``: mostly the age of a pressure frame that did not come,
  i.e. a late rig),
  ``overrun_rate_pct`` of the 1 kHz loop (``overruns_late_step``: commands after the next
  tick, ``overruns_skipped_tick``: ticks skipped, the loop held up for whole periods), the
  step time, how many periods stepped at the
  input deadline (a stream missing) and the 1-min load average before and after the run
  (``load_avg_1min``; the percentiles depend on it), ``cpu``: how busy all CPUs were and the
  share the hypervisor took (``steal_pct``, /proc/stat), and ``rig``: the rig's periods and
  overruns (a rig that falls behind delays every frame the daemon waits for). The daemon
  runs under cProfile with ``--loop-profile FILE``. The daemon is the period's clock
  (``period_sync``, it sends the SYNC the rig's nodes answer); ``--loop-tick`` runs it
  on its clock tick instead (``period_sync = false``), for comparison. By default the daemon
  polls in its waits (``busy_poll = true``, docs/bus.md) pinned to the last CPU, with the rig
  and this host process on the others, and every other task that may be moved kept off the
  daemon's CPU (its ``isolate_cpu``) (``set_up``); ``--loop-sleep`` lets it sleep in its waits,
  ``--loop-no-isolate`` leaves other tasks on its CPU and ``--loop-no-pin`` pins nothing.
  ``machine_floor``, measured just before the run (on the daemon's CPU, isolated as for the
  run): how late a 0.4 ms sleep wakes under SCHED_FIFO (p50/p99) and how often a thread that
  never sleeps is held up for more than 0.3 ms (per second), i.e. what the machine does to
  any loop. ``backlog_frames``: the frames that waited while the daemon started, read before
  its first tick.

* with ``--recording FILE``: the measured load of every bus in a recording (e.g. a
  ``replay --bus socketcan:vcan0 --drive-bus socketcan:vcan1 --valve-bus
  socketcan:vcan2`` run): each frame's worst-case length (eha_ctrl.io.busload.frame_bits)
  summed per bus over the recorded periods (HOST_Sync count x 1 ms). The machine bus (the
  project DBC's frames) at its DBC rates (1 Mbit/s nominal, 5 Mbit/s data), the inverter
  bus (other 11-bit frames: CiA 402) and the valve bus (the mapping's messages) at
  ``--drive-bitrate`` (classic CAN). A lockstep recording has no CANopen SYNC: the
  ``*_realtime_pct`` figures add the DLC-0 SYNC the daemon produces every period in real
  time and count CTRL_Status at its real-time cycle (10 ms; every period in lockstep).
  ``frames_per_channel`` shows which frames each recorded channel carried.

Last line: a JSON object.

    .venv/bin/python bench/bus.py [--n 2000] [--udp] [--loop 10]
    .venv/bin/python bench/bus.py --recording out/drives/recordings/CASE.blf
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import can
import numpy as np

import can_db
from eha_ctrl.io.busload import bus_load
from eha_ctrl.io.codec import Codec, si_unit
from eha_ctrl.io.host import MOTION_REQ, motion_request_signals
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter
from eha_ctrl.process import isolate_cpu, restore_affinity
from eha_ctrl.types import Request

STAND_IN = "trivial stand-in responder (valve current = f(p_pist)), not the controller"
NETNS_SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"


def values(codec: Codec, name: str, k: int) -> dict[str, float]:
    """In-range SI values for every signal of ``name`` except CRC and counter."""
    out = {}
    for i, s in enumerate(codec.message(name).signals):
        if s.name.endswith(("_Crc", "_Counter")) and name != "HOST_Sync":
            continue
        frac = ((i * 7 + k * 3) % 11) / 10.0
        out[s.name] = (s.minimum + frac * (s.maximum - s.minimum)) * si_unit(s.unit)[1]
    return out


def decode_cost(codec: Codec, reps: int = 300) -> dict[str, float]:
    """Mean time per frame [µs] of decode, the full receive path, the transmit path, and of
    cantools' own strict encode and decode (see module doc)."""
    tx = Transmitter(None, codec)
    names = [m.name for m in codec.db.messages]
    frames = [tx.frame(n, values(codec, n, 1)) for n in names]
    full_values = [dict(codec.decode(f.arbitration_id, f.data)[1]) for f in frames]
    msgs = [codec.message(n) for n in names]

    def per_frame(fn: Callable[[], object]) -> float:
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        return (time.perf_counter() - t0) / (reps * len(frames)) * 1e6

    def dec() -> None:
        for f in frames:
            codec.decode(f.arbitration_id, f.data)

    def dec_cantools() -> None:
        for m, f in zip(msgs, frames, strict=True):
            m.decode(bytes(f.data), decode_choices=False, scaling=True)

    def enc_cantools() -> None:
        for m, v in zip(msgs, full_values, strict=True):
            m.encode({k: codec.to_dbc(k, x) for k, x in v.items()}, scaling=True,
                     padding=False, strict=True)

    sig = [values(codec, n, 1) for n in names]

    def tx_path() -> None:
        for n, v in zip(names, sig, strict=True):
            tx.frame(n, v)

    out = {"decode": per_frame(dec), "tx": per_frame(tx_path),
           "decode_cantools": per_frame(dec_cantools),
           "encode_cantools": per_frame(enc_cantools)}
    # the full receive path needs a fresh counter each time: pre-build the frame sequence
    seq = [tx.frame(n, values(codec, n, 1)) for _ in range(reps) for n in names]
    rx = Receiver(codec)
    t0 = time.perf_counter()
    for i, f in enumerate(seq):
        rx.on_frame(f, float(i))
    out["rx"] = (time.perf_counter() - t0) / len(seq) * 1e6
    assert not rx.drops, dict(rx.drops)
    return out


def responder(bus: can.BusABC, codec: Codec, n: int, out: list[float]) -> None:
    """Receive n sensor frames, answer each with a valve command (the stand-in step)."""
    rx = Receiver(codec)
    tx = Transmitter(bus, codec)
    while len(out) < n:
        msg = bus.recv(5.0)
        if msg is None:
            break
        t_rx = time.perf_counter()
        if rx.on_frame(msg, t_rx) != "SENS_Pressures":
            continue
        p = rx.store.get("Press_Pist", t_rx, 0.01)
        current = 0.0 if p is None else min(1.5, p / 400e5 * 1.5)  # the stand-in "step"
        tx.send("CTRL_ValveCmd", {"ValveCmd_DiffPist": 0, "ValveCmd_DiffRod": 0,
                                  "ValveCmd_LhPist": current, "ValveCmd_LhRod": 0.0})
        out.append((time.perf_counter() - t_rx) * 1e6)


def sensor(bus: can.BusABC, codec: Codec, n: int) -> list[float]:
    """Send n sensor frames, each after the previous command came back; round trips [µs]."""
    tx = Transmitter(bus, codec)
    rtt = []
    for k in range(n):
        t0 = time.perf_counter()
        tx.send("SENS_Pressures", values(codec, "SENS_Pressures", k))
        while True:
            msg = bus.recv(5.0)
            if msg is None:
                raise RuntimeError(f"no command back after {k} frames")
            if msg.arbitration_id == 0x110:
                break
        rtt.append((time.perf_counter() - t0) * 1e6)
    return rtt


def pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(a), q)) if a else float("nan")


def virtual_latency(codec: Codec, n: int) -> dict[str, float]:
    a = can.Bus(interface="virtual", channel="eha-bench", fd=True)
    b = can.Bus(interface="virtual", channel="eha-bench", fd=True)
    react: list[float] = []
    th = threading.Thread(target=responder, args=(b, codec, n, react), daemon=True)
    th.start()
    try:
        rtt = sensor(a, codec, n)
    finally:
        th.join(10)
        a.shutdown()
        b.shutdown()
    return {"p50": pct(react, 50), "p99": pct(react, 99), "rtt_p50": pct(rtt, 50),
            "rtt_p99": pct(rtt, 99), "n": len(react)}


def udp_bus() -> can.BusABC:
    from can.interfaces.udp_multicast import UdpMulticastBus

    return can.Bus(interface="udp_multicast", channel=UdpMulticastBus.DEFAULT_GROUP_IPv4, fd=True)


def udp_inner(n: int) -> dict[str, float]:
    """Inside the private namespace: responder in a child process, sensor here."""
    child = subprocess.Popen([sys.executable, __file__, "--udp-responder", str(n)],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    if child.stdout.readline().strip() != "ready":  # the child has joined the group
        raise RuntimeError("responder process did not start")
    codec = Codec()
    bus = udp_bus()
    try:
        rtt = sensor(bus, codec, n)
    finally:
        bus.shutdown()
    out, _ = child.communicate(timeout=60)
    react = json.loads(out.strip().splitlines()[-1])
    return {"p50": pct(react, 50), "p99": pct(react, 99), "rtt_p50": pct(rtt, 50),
            "rtt_p99": pct(rtt, 99), "n": len(react)}


def udp_latency(n: int) -> dict[str, float] | str:
    """Run udp_inner in a fresh network namespace (never on the host's interfaces)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        return "skipped: needs root, unshare and ip for a private network namespace"
    cmd = f"{NETNS_SETUP} && exec {sys.executable} {__file__} --udp-inner {n}"
    res = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True, text=True,
                         timeout=600)
    if res.returncode != 0:
        return f"failed: {res.stderr.strip()[-300:]}"
    return json.loads(res.stdout.strip().splitlines()[-1])


FLOOR_PROBE = """
import json, os, time
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    fifo = True
except OSError:
    fifo = False
late = []
for _ in range(2000):
    t0 = time.monotonic(); time.sleep(4e-4); late.append(time.monotonic() - t0 - 4e-4)
late.sort()
os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
held, t_end = 0, time.monotonic() + 1.0
last = time.monotonic()
while last < t_end:
    t = time.monotonic()
    held += t - last > 3e-4
    last = t
print(json.dumps({"fifo": fifo, "p50": late[1000] * 1e6, "p99": late[1980] * 1e6,
                  "held_per_s": held}))
"""


def machine_floor(cpu: int | None) -> dict[str, object]:
    """What the machine itself does to a real-time loop, measured before the run: how late a
    0.4 ms sleep wakes (SCHED_FIFO where granted; p50/p99 of 2000) and how often a thread
    that never sleeps is held up for more than 0.3 ms (per second, on the daemon's CPU)."""
    pre = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    res = subprocess.run([sys.executable, "-c", FLOOR_PROBE], capture_output=True, text=True,
                         timeout=60, preexec_fn=pre)
    if res.returncode != 0:
        return {"error": res.stderr.strip()[-200:]}
    f = json.loads(res.stdout)
    return {"sleep_wakeup_late_p50_us": round(f["p50"], 1),
            "sleep_wakeup_late_p99_us": round(f["p99"], 1), "sleep_sched_fifo": f["fifo"],
            "spinning_thread_held_over_300us_per_s": f["held_per_s"]}


def loop_inner(seconds: float, tick: bool = False, profile: str | None = None,
               sleep: bool = False, pin: bool = True, rig_poll: bool = False,
               isolate: bool = True) -> dict[str, object]:
    """In the private namespace: rig + daemon in real time on udp_multicast, we are the host
    (``tick``: the daemon steps on its clock tick, not on the period's inputs; ``profile``:
    run the daemon under cProfile and write its statistics to this file; ``sleep``: the
    daemon sleeps in its waits instead of polling (``busy_poll = false``); ``pin``: the
    daemon on the last CPU, rig and host on the others; ``rig_poll``: the rig polls too;
    ``isolate``: with ``pin``, every other task that may be moved is kept off the daemon's
    CPU, for the machine floor (here) and for the run (the daemon's ``isolate_cpu``))."""
    import math
    import tempfile

    from can.interfaces.udp_multicast import UdpMulticastBus

    group = UdpMulticastBus.DEFAULT_GROUP_IPv4
    tmp = tempfile.mkdtemp()
    stats = os.path.join(tmp, "loop.json")
    common = ["--interface", "udp_multicast", "--channel", group]
    ncpu = os.cpu_count() or 1
    daemon_cpu = ncpu - 1 if pin and ncpu >= 2 else None
    others = set(range(ncpu - 1)) if daemon_cpu is not None else None
    lines = [f"busy_poll = {'false' if sleep else 'true'}"]
    if tick:
        lines.append("period_sync = false")
    isolate = isolate and daemon_cpu is not None
    if daemon_cpu is not None:
        lines.append(f"cpu = {daemon_cpu}")
        os.sched_setaffinity(0, others)  # the host
        if isolate:
            lines.append("isolate_cpu = true")
    with open(os.path.join(tmp, "daemon.toml"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    config = ["--config", fh.name]
    moved = isolate_cpu(daemon_cpu) if isolate and daemon_cpu is not None else {}
    try:
        floor = machine_floor(daemon_cpu)
    finally:
        restore_affinity(moved)
    # the rig runs until the daemon is done (stopped by SIGTERM then; the duration only bounds
    # a rig left behind): the daemon's start-up takes seconds on a loaded machine
    rig_log = open(os.path.join(tmp, "rig.log"), "w")  # noqa: SIM115 - closed below
    rig = subprocess.Popen([sys.executable, "-m", "hil", "rig", *common, "--x0", "0.15",
                            "--duration", str(seconds + 600.0),
                            *(["--busy-poll"] if rig_poll else [])], stdout=subprocess.PIPE,
                           stderr=rig_log, text=True,
                           preexec_fn=(lambda: os.sched_setaffinity(0, others)) if others
                           else None)
    assert rig.stdout is not None
    rig.stdout.readline()
    prof = ["-m", "cProfile", "-o", os.path.abspath(profile)] if profile else []
    ctl = subprocess.Popen([sys.executable, *prof, "-m", "eha_ctrl.cli", "run", *common, *config,
                            "--duration", str(seconds), "--stats", stats],
                           stdout=subprocess.PIPE, text=True)
    assert ctl.stdout is not None
    ctl.stdout.readline()
    bus = udp_bus()
    tx = Transmitter(bus)
    t0 = time.monotonic()
    due = t0
    try:
        while ctl.poll() is None and time.monotonic() - t0 < seconds + 10:
            t = time.monotonic() - t0
            v = 0.05 * math.sin(2 * math.pi * 0.25 * t)  # a slow extend/retract
            tx.send(MOTION_REQ, motion_request_signals(Request(v=v)))
            tx.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -10e3})
            due += 0.01
            time.sleep(max(0.0, due - time.monotonic()))
    finally:
        bus.shutdown()
        ctl.wait(timeout=30)
        rig.terminate()
        rig.wait(timeout=30)
        rig_log.close()
    with open(stats) as fh:
        out: dict[str, object] = json.load(fh)
    with open(rig_log.name) as fh:  # the rig's last line: periods=N overruns=N drops={...}
        m = re.search(r"periods=(\d+) overruns=(\d+)", fh.read())
    if m:
        out["rig"] = {"periods": int(m[1]), "overruns": int(m[2]),
                      "overrun_rate_pct": 100.0 * int(m[2]) / max(1, int(m[1]))}
    out["set_up"] = {"busy_poll": not sleep, "rig_busy_poll": rig_poll, "daemon_cpu": daemon_cpu,
                     "rig_and_host_cpus": sorted(others) if others else None,
                     "daemon_cpu_isolated": isolate, "tasks_moved_off_it": len(moved)}
    out["machine_floor"] = floor
    return out


def recording_load(path: str, drive_bitrate: float, period: float = 1e-3,
                   mapping: str | None = None) -> dict[str, object]:
    """Measured worst-case load per bus of a recording (see module doc)."""
    from eha_ctrl.drives.mapped import example_mapping
    from eha_ctrl.drives.mapping import load_mapping
    from eha_ctrl.io.busload import bus_rates, frame_bits
    from recordings.recorder import read_log

    db = can_db.load_database()
    nominal, data = bus_rates(db)
    own = {(m.frame_id, m.is_extended_frame) for m in db.messages}
    vm = load_mapping(mapping or example_mapping())
    valve_ids = {(m.frame_id, m.is_extended) for m in vm.messages.values()}
    sync_id = db.get_message_by_name("HOST_Sync").frame_id
    status_id = db.get_message_by_name("CTRL_Status").frame_id
    frames = read_log(path)
    periods = sum(1 for m in frames if m.arbitration_id == sync_id and not m.is_extended_id)
    if periods == 0:
        raise SystemExit(f"bus.py: {path}: expected HOST_Sync frames, but got none")
    t = periods * period
    status_time = 0.0  # lockstep sends CTRL_Status every period, real time every 10th
    time_on = {"machine": 0.0, "inverter": 0.0, "valves": 0.0}
    count = dict.fromkeys(time_on, 0)
    per_channel: dict[str, dict[str, int]] = {}
    for m in frames:
        if m.is_error_frame:
            continue
        key = (m.arbitration_id, m.is_extended_id)
        bus = "machine" if key in own else "valves" if key in valve_ids else "inverter"
        nb, db_ = frame_bits(len(m.data), fd=m.is_fd, brs=m.bitrate_switch,
                             extended=m.is_extended_id)
        dt = nb / (nominal if bus == "machine" else drive_bitrate) + (db_ / data if db_ else 0)
        time_on[bus] += dt
        count[bus] += 1
        if bus == "machine" and m.arbitration_id == status_id:
            status_time += dt
        ch = per_channel.setdefault(str(m.channel), {})
        ch[bus] = ch.get(bus, 0) + 1
    sync = frame_bits(0, fd=False)[0] / drive_bitrate / period if count["inverter"] else 0.0

    def pct(x: float) -> float:
        return round(100 * x / t, 1)

    out: dict[str, object] = {
        "recording": str(path), "periods": periods,
        "machine_bus_pct": pct(time_on["machine"]),
        "machine_bus_realtime_pct": pct(time_on["machine"] - 0.9 * status_time),
        "inverter_bus_pct": pct(time_on["inverter"]),
        "inverter_bus_realtime_pct": round(pct(time_on["inverter"]) + 100 * sync, 1),
        "valve_bus_pct": pct(time_on["valves"]),
        "drive_bus_realtime_pct": round(pct(time_on["inverter"] + time_on["valves"])
                                        + 100 * sync, 1),
        "frames_per_s": {k: round(v / t) for k, v in count.items()},
        "rates": {"machine_nominal": nominal, "machine_data": data, "drive": drive_bitrate},
        "frames_per_channel": per_channel,
    }
    return out


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="latency samples per bus")
    ap.add_argument("--udp", action="store_true", help="also measure udp_multicast (netns)")
    ap.add_argument("--udp-inner", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--udp-responder", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--loop", type=float, default=0.0,
                    help="also run daemon + rig in real time for this many seconds (netns)")
    ap.add_argument("--loop-inner", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--loop-tick", action="store_true",
                    help="--loop: the daemon steps on its clock tick (period_sync = false)")
    ap.add_argument("--loop-sleep", action="store_true",
                    help="--loop: the daemon sleeps in its waits (busy_poll = false)")
    ap.add_argument("--loop-rig-poll", action="store_true",
                    help="--loop: the rig polls its bus too (hil rig --busy-poll)")
    ap.add_argument("--loop-no-pin", action="store_true",
                    help="--loop: no CPU pinning (default: the daemon on the last CPU, rig "
                         "and host on the others)")
    ap.add_argument("--loop-no-isolate", action="store_true",
                    help="--loop: leave other tasks on the daemon's CPU (default: moved off it "
                         "for the run, the daemon's isolate_cpu)")
    ap.add_argument("--loop-profile", metavar="FILE",
                    help="--loop: run the daemon under cProfile, its statistics to FILE "
                         "(the figures then include the profiler's cost)")
    ap.add_argument("--recording", help="measure the load per bus of this recording instead")
    ap.add_argument("--drive-bitrate", type=float, default=1e6,
                    help="--recording: the drive bus's (classic) bit rate [bit/s]")
    return ap


def _inner(args: argparse.Namespace) -> dict[str, object] | list[float] | None:
    """The result of a mode this script runs in a child process (None: the main run)."""
    if args.loop_inner:
        return loop_inner(args.loop_inner, args.loop_tick, args.loop_profile, args.loop_sleep,
                          not args.loop_no_pin, args.loop_rig_poll, not args.loop_no_isolate)
    if args.udp_responder:
        react: list[float] = []
        bus = udp_bus()
        codec = Codec()
        print("ready", flush=True)
        try:
            responder(bus, codec, args.udp_responder, react)
        finally:
            bus.shutdown()
        return react
    if args.udp_inner:
        return udp_inner(args.udp_inner)
    return None


def _virtual_result(n: int) -> dict[str, object]:
    codec = Codec()
    load = bus_load(can_db.load_database())
    cost = decode_cost(codec)
    dec, full = cost["decode"], cost["rx"]
    print(f"decode: {dec:.1f} µs/frame; full receive path (E2E+decode+store): {full:.1f} µs/frame;"
          f" transmit path (encode+E2E+message): {cost['tx']:.1f} µs/frame; cantools' own "
          f"decode {cost['decode_cantools']:.1f}, strict encode {cost['encode_cantools']:.1f} "
          f"µs/frame")
    print(f"bus load (worst case, default set-up): {100 * load.total:.1f} %")
    virt = virtual_latency(codec, n)
    print(f"virtual, {STAND_IN}: reaction p50 {virt['p50']:.0f} µs p99 {virt['p99']:.0f} µs; "
          f"round trip p50 {virt['rtt_p50']:.0f} µs p99 {virt['rtt_p99']:.0f} µs")
    return {
        "decode_us_per_frame": round(dec, 2),
        "rx_us_per_frame": round(full, 2),
        "tx_us_per_frame": round(cost["tx"], 2),
        "decode_cantools_us_per_frame": round(cost["decode_cantools"], 2),
        "encode_cantools_us_per_frame": round(cost["encode_cantools"], 2),
        "bus_load_pct": round(100 * load.total, 2),
        "where": "python-can virtual (one process, responder thread)",
        "responder": STAND_IN,
        "reaction_latency_p50_us": round(virt["p50"], 1),
        "reaction_latency_p99_us": round(virt["p99"], 1),
        "round_trip_p50_us": round(virt["rtt_p50"], 1),
        "round_trip_p99_us": round(virt["rtt_p99"], 1),
        "samples": virt["n"],
        "load_avg_1min": round(os.getloadavg()[0], 2),  # p99 figures depend on it
        "cpus": os.cpu_count(),
    }


def _udp_result(n: int) -> dict[str, object] | str:
    udp = udp_latency(n)
    if not isinstance(udp, dict):
        print(f"udp_multicast: {udp}")
        return udp
    print(f"udp_multicast (2 processes, private netns): reaction p50 {udp['p50']:.0f} µs "
          f"p99 {udp['p99']:.0f} µs; round trip p50 {udp['rtt_p50']:.0f} µs "
          f"p99 {udp['rtt_p99']:.0f} µs")
    return {
        "where": "python-can udp_multicast, 2 processes, private network namespace",
        "reaction_latency_p50_us": round(udp["p50"], 1),
        "reaction_latency_p99_us": round(udp["p99"], 1),
        "round_trip_p50_us": round(udp["rtt_p50"], 1),
        "round_trip_p99_us": round(udp["rtt_p99"], 1),
        "samples": udp["n"],
    }


def _cpu_times() -> tuple[int, int, int] | None:
    """(total, idle + iowait, steal) jiffies of all CPUs since boot (/proc/stat), or None."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return sum(f[:8]), f[3] + f[4], f[7] if len(f) > 7 else 0


def _loop_result(seconds: float, tick: bool, profile: str | None = None, sleep: bool = False,
                 pin: bool = True, rig_poll: bool = False, isolate: bool = True
                 ) -> dict[str, object] | str:
    """Daemon and rig in real time over udp_multicast for ``seconds`` (private netns)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return "skipped: needs root and unshare for a private network namespace"
    cmd = (f"{NETNS_SETUP} && exec {sys.executable} {__file__} --loop-inner {seconds}"
           + (" --loop-tick" if tick else "") + (" --loop-sleep" if sleep else "")
           + ("" if pin else " --loop-no-pin") + (" --loop-rig-poll" if rig_poll else "")
           + ("" if isolate else " --loop-no-isolate")
           + (f" --loop-profile {shlex.quote(os.path.abspath(profile))}" if profile else ""))
    load_before = os.getloadavg()[0]
    cpu_before = _cpu_times()
    res = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True,
                         text=True, timeout=600)
    load_after = os.getloadavg()[0]
    cpu_after = _cpu_times()
    cpu: dict[str, float] = {}
    if cpu_before and cpu_after and cpu_after[0] > cpu_before[0]:
        total = cpu_after[0] - cpu_before[0]
        cpu = {"busy_pct": round(100 * (1 - (cpu_after[1] - cpu_before[1]) / total), 1),
               "steal_pct": round(100 * (cpu_after[2] - cpu_before[2]) / total, 1)}
    if res.returncode != 0:
        return f"failed: {res.stderr.strip()[-400:]}"
    lp = json.loads(res.stdout.strip().splitlines()[-1])
    loop = {
        "where": "udp_multicast, controller daemon and rig as real-time processes, "
                 "private network namespace",
        "reaction_latency_p50_us": round(lp.get("reaction_p50_us", float("nan")), 1),
        "reaction_latency_p99_us": round(lp.get("reaction_p99_us", float("nan")), 1),
        # the same split by the kind of step: on the period's complete set (the daemon's own
        # time), at the input deadline (mostly the age of a frame that did not come)
        "reaction_on_complete_set_p50_us": round(lp.get("reaction_on_set_p50_us", float("nan")),
                                                 1),
        "reaction_on_complete_set_p99_us": round(lp.get("reaction_on_set_p99_us", float("nan")),
                                                 1),
        "reaction_at_deadline_p50_us": round(lp.get("reaction_at_deadline_p50_us",
                                                    float("nan")), 1),
        "overrun_rate_pct": round(lp["overrun_rate_pct"], 3),
        # overruns by kind: commands after the next tick / ticks skipped (held up for whole
        # periods: on a virtual machine mostly its CPUs held by the hypervisor)
        "overruns_late_step": lp.get("overruns_late_step"),
        "overruns_skipped_tick": lp.get("overruns_skipped_tick"),
        "step_p50_us": round(lp.get("step_p50_us", float("nan")), 1),
        "step_p99_us": round(lp.get("step_p99_us", float("nan")), 1),
        "steps": lp["steps"],
        "max_lateness_us": round(lp.get("max_lateness_us", float("nan")), 1),
        # frames that waited while the daemon started, read before its first tick
        "backlog_frames": lp.get("backlog_frames"),
        "drops": lp.get("drops", {}),
        "clock": "clock tick" if tick else
                 "period_sync: the daemon's SYNC, step on the period's inputs",
        "steps_at_deadline": lp.get("steps_at_deadline"),
        "deadline_step_rate_pct": round(lp.get("deadline_step_rate_pct", 0.0), 3),
        "missing_at_deadline": {k[8:]: v for k, v in lp.items() if k.startswith("missing_")},
        "rig": lp.get("rig", {}),
        # busy polling and pinning of this run, and the machine's own wake-up and hold-up
        # figures measured just before it (the floor no loop on this machine gets under)
        "set_up": lp.get("set_up", {}),
        "machine_floor": lp.get("machine_floor", {}),
        "load_avg_1min": {"before": round(load_before, 2), "after": round(load_after, 2)},
        # all CPUs over the run (rig start-up included): busy, and stolen by the hypervisor
        # (a virtual machine's CPUs held for tens of milliseconds delay every process)
        "cpu": cpu,
    }
    print(f"real loop over udp_multicast: reaction p50 {loop['reaction_latency_p50_us']} µs "
          f"p99 {loop['reaction_latency_p99_us']} µs (steps on the complete set: p50 "
          f"{loop['reaction_on_complete_set_p50_us']} µs p99 "
          f"{loop['reaction_on_complete_set_p99_us']} µs; {loop['deadline_step_rate_pct']} % "
          f"at the deadline); overruns {loop['overrun_rate_pct']} % ("
          f"{loop['overruns_late_step']} late steps, {loop['overruns_skipped_tick']} skipped "
          f"ticks); "
          f"load average (1 min) {load_before:.2f} -> {load_after:.2f}; CPU {cpu}; set-up "
          f"{loop['set_up']}; machine floor {loop['machine_floor']}")
    return loop


def main() -> int:
    args = _parser().parse_args()
    if args.recording:
        rl = recording_load(args.recording, args.drive_bitrate)
        print(f"machine bus {rl['machine_bus_realtime_pct']} %, inverter bus "
              f"{rl['inverter_bus_realtime_pct']} %, valve bus {rl['valve_bus_pct']} %, both "
              f"drives on one bus {rl['drive_bus_realtime_pct']} % (real-time cycles)")
        print(json.dumps(rl))
        return 0
    inner = _inner(args)
    if inner is not None:
        print(json.dumps(inner))
        return 0
    result = _virtual_result(args.n)
    if args.udp:
        result["udp_multicast"] = _udp_result(args.n)
    if args.loop > 0:
        loop = _loop_result(args.loop, args.loop_tick, args.loop_profile, args.loop_sleep,
                            not args.loop_no_pin, args.loop_rig_poll, not args.loop_no_isolate)
        result["loop"] = loop
        if isinstance(loop, dict):
            for key in ("reaction_latency_p50_us", "reaction_latency_p99_us",
                        "overrun_rate_pct", "where"):
                result[key] = loop[key]
            result.pop("responder", None)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
