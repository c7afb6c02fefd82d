"""Soak: the controller daemon and the simulated rig over a bus in real time, bounded.

    .venv/bin/python bench/soak.py [--minutes 10]

Both run as processes (``eha-ctrl run`` and ``python -m hil rig``) on python-can
``udp_multicast`` inside a private network namespace (``unshare -n``, loopback only, a
224.0.0.0/4 route; needs root), never on the machine's own interfaces. This process is
the host: it drives a slow extend/retract under a 20 kN load, resets after any HOLD, and
samples the resident memory of both processes every 5 s. Memory must stay flat (≤ 1 %
RSS growth from the end of the warm-up, the first 20 % of the run, to the end) and the
daemon's overruns must not grow (the count in the last third of the run at most 25 % above
the middle third's, plus 5: overruns on a shared machine follow its load, a leak or a
slowing step makes them climb steadily). The last line is JSON with every counter.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

NETNS_SETUP = ("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo")


def rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def _start(common: list[str], tmp: str) -> tuple[subprocess.Popen[str], subprocess.Popen[str],
                                                 Any]:
    """The rig and the daemon as processes, each after its ready line."""
    rig = subprocess.Popen([sys.executable, "-m", "hil", "rig", *common, "--x0", "0.15",
                            "--force0", "-20000", "--stats", os.path.join(tmp, "rig.json")],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert rig.stdout is not None
    rig.stdout.readline()
    ctl_err = open(os.path.join(tmp, "ctl.log"), "w+")  # noqa: SIM115 - read back at the end
    ctl = subprocess.Popen([sys.executable, "-m", "eha_ctrl.cli", "run", *common],
                           stdout=subprocess.PIPE, stderr=ctl_err, text=True)
    assert ctl.stdout is not None
    ctl.stdout.readline()
    return rig, ctl, ctl_err


class _Host:
    """The host side: a slow extend/retract under 20 kN, a reset after any HOLD, samples of
    both processes' memory and the daemon's overruns every 5 s."""

    def __init__(self, bus: Any, ctl: subprocess.Popen[str], rig: subprocess.Popen[str]) -> None:
        from eha_ctrl.io.codec import Codec
        from eha_ctrl.io.host import HostSender
        from eha_ctrl.io.tx import Transmitter

        self.bus, self.ctl, self.rig = bus, ctl, rig
        self.codec = Codec()
        self.tx = Transmitter(bus, self.codec)
        self.host = HostSender(self.tx)
        self.id_status = self.codec.message("CTRL_Status").frame_id
        self.id_motion = self.codec.message("SENS_Motion").frame_id
        self.samples: list[tuple[float, int, int, int]] = []  # t, rss ctl, rss rig, overruns
        self.last: dict[str, int] = {}
        self.holds = self.resets = self.frames = self.status_frames = self.motion_frames = 0
        self.hold = False
        self.reset_until = 0.0

    def run(self, seconds: float) -> float:
        """Drive the run for ``seconds`` [s] (or until a process ends); the elapsed time [s]."""
        from eha_ctrl.types import Request

        t0 = time.monotonic()
        next_tx = next_sample = t0
        while True:
            now = time.monotonic()
            t = now - t0
            if t >= seconds or self.ctl.poll() is not None or self.rig.poll() is not None:
                return time.monotonic() - t0
            if now >= next_tx:
                v = 0.05 * math.sin(2 * math.pi * t / 8.0)
                self.host.send(Request(v=v, reset=t < self.reset_until))
                self.tx.send("HOST_RigForceReq", {"RigForce_Enable": 1,
                                                  "RigForce_Force": -20e3})
                next_tx += 0.005
            if now >= next_sample:
                self.samples.append((t, rss_kb(self.ctl.pid), rss_kb(self.rig.pid),
                                     self.last.get("CtrlSt_Overruns", 0)))
                next_sample += 5.0
            msg = self.bus.recv(timeout=max(0.0, min(next_tx, next_sample) - time.monotonic()))
            if msg is not None:
                self._seen(msg, t)

    def _seen(self, msg: Any, t: float) -> None:
        self.frames += 1
        if msg.arbitration_id == self.id_motion:
            self.motion_frames += 1
        elif msg.arbitration_id == self.id_status:
            self.status_frames += 1
            _, sig = self.codec.decode(msg.arbitration_id, msg.data)
            self.last = {k: int(v) for k, v in sig.items()}
            if sig["CtrlSt_Hold"] and not self.hold:
                self.holds += 1
                if t >= self.reset_until:
                    self.resets += 1
                    self.reset_until = t + 0.05
            self.hold = bool(sig["CtrlSt_Hold"])


def _growth(a: int, b: int) -> float | None:
    return round(100.0 * (b - a) / a, 3) if a > 0 and b > 0 else None


def _summary(h: _Host, elapsed: float, rig_st: dict[str, Any],
             stopped: list[str]) -> dict[str, object]:
    """The soak's figures from the host's samples (warm-up: the first 20 % of the run)."""
    samples, last = h.samples, h.last
    warm = [s for s in samples if s[0] >= 0.2 * elapsed]
    ctl0, rig0 = (warm[0][1], warm[0][2]) if warm else (-1, -1)
    ctl1, rig1 = (samples[-1][1], samples[-1][2]) if samples else (-1, -1)
    third = [s for s in samples if s[0] >= elapsed / 3]
    mid = [s for s in third if s[0] < 2 * elapsed / 3]
    ovr_mid = (mid[-1][3] - mid[0][3]) if len(mid) > 1 else 0
    late = [s for s in samples if s[0] >= 2 * elapsed / 3]
    ovr_late = (samples[-1][3] - late[0][3]) if late else 0
    g_ctl, g_rig = _growth(ctl0, ctl1), _growth(rig0, rig1)
    return {
        "bus": "udp_multicast (private network namespace)",
        "minutes": round(elapsed / 60.0, 2),
        "rss_ctl_kb": [ctl0, ctl1], "rss_ctl_growth_pct": g_ctl,
        "rss_rig_kb": [rig0, rig1], "rss_rig_growth_pct": g_rig,
        "memory_flat": bool(g_ctl is not None and g_ctl <= 1.0
                            and g_rig is not None and g_rig <= 1.0),
        "daemon_overruns": last.get("CtrlSt_Overruns"),
        "daemon_overruns_mid_third": ovr_mid, "daemon_overruns_last_third": ovr_late,
        "overruns_not_growing": ovr_late <= 1.25 * ovr_mid + 5,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "daemon_drops": {k: last.get(k) for k in ("CtrlSt_DropCrc", "CtrlSt_DropRepeat",
                                                  "CtrlSt_DropJump")},
        "rig": rig_st,
        "holds": h.holds, "resets": h.resets, "frames_seen": h.frames,
        "status_frames": h.status_frames, "motion_frames": h.motion_frames,
        "daemon_exit": stopped[-1] if stopped else None,
        "rss_samples": len(samples),
    }


def inner(minutes: float) -> dict[str, object]:
    """The soak inside the network namespace: start, drive, stop, summarise."""
    import can
    from can.interfaces.udp_multicast import UdpMulticastBus

    group = UdpMulticastBus.DEFAULT_GROUP_IPv4
    common = ["--interface", "udp_multicast", "--channel", group]
    tmp = tempfile.mkdtemp(prefix="eha-soak-")
    rig, ctl, ctl_err = _start(common, tmp)
    bus = can.Bus(interface="udp_multicast", channel=group, fd=True)
    h = _Host(bus, ctl, rig)
    try:
        elapsed = h.run(minutes * 60.0)
    finally:
        bus.shutdown()
        for p in (ctl, rig):
            if p.poll() is None:
                p.terminate()
        for p in (ctl, rig):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    rig_stats = Path(tmp) / "rig.json"
    rig_st = json.loads(rig_stats.read_text()) if rig_stats.exists() else {}
    ctl_err.seek(0)
    stopped = [ln.strip() for ln in ctl_err if "stopped after" in ln]
    ctl_err.close()
    shutil.rmtree(tmp, ignore_errors=True)
    return _summary(h, elapsed, rig_st, stopped)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.inner:
        print(json.dumps(inner(args.minutes)))
        return 0
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        print(json.dumps({"skipped": "needs root, unshare and ip for a private network "
                          "namespace (udp_multicast must not leave the machine)"}))
        return 2
    cmd = f"{NETNS_SETUP} && exec {sys.executable} {__file__} --inner --minutes {args.minutes}"
    p = subprocess.run(["unshare", "-n", "sh", "-c", cmd], capture_output=True, text=True,
                       timeout=args.minutes * 60 + 300)
    sys.stderr.write(p.stderr[-3000:])
    lines = p.stdout.strip().splitlines()
    res = json.loads(lines[-1]) if lines else {"error": f"exit {p.returncode}"}
    ok = bool(res.get("memory_flat")) and bool(res.get("overruns_not_growing"))
    res["ok"] = ok
    print(json.dumps(res))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
