"""Run inside a private network namespace: start the daemon, SIGTERM it, report what it sent.

Prints one JSON line: the daemon's exit status and the last inverter and valve commands.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import can

from eha_ctrl.io.codec import Codec

GROUP = "239.74.163.2"


def main() -> int:
    codec = Codec()
    bus = can.Bus(interface="udp_multicast", channel=GROUP, fd=True)
    ctl = subprocess.Popen([sys.executable, "-m", "eha_ctrl.cli", "run", "--interface",
                            "udp_multicast", "--channel", GROUP, "--duration", "30"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert ctl.stdout is not None
    ready = ctl.stdout.readline().strip()
    t0 = time.monotonic()
    seen = 0
    while time.monotonic() - t0 < 1.0:  # the loop runs (inputs absent: it holds, but sends)
        msg = bus.recv(timeout=0.1)
        if msg is not None and msg.arbitration_id in (0x100, 0x110):
            seen += 1
    ctl.send_signal(signal.SIGTERM)
    last: dict[str, dict[str, float]] = {}
    t1 = time.monotonic()
    while time.monotonic() - t1 < 2.0:
        msg = bus.recv(timeout=0.1)
        if msg is not None and msg.arbitration_id in (0x100, 0x110):
            name, values = codec.decode(msg.arbitration_id, msg.data)
            last[name] = {k: float(v) for k, v in values.items()}
    rc = ctl.wait(timeout=10)
    bus.shutdown()
    print(json.dumps({"ready": ready, "seen": seen, "rc": rc, "last": last,
                      "stderr_tail": (ctl.stderr.read() if ctl.stderr else "")[-400:]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
