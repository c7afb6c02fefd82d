"""Process set-up of the controller daemon: real-time scheduling and systemd notification.

:func:`realtime_setup` asks for SCHED_FIFO, locked memory and CPU affinity and reports what
was not granted (a warning each, the daemon runs on); :func:`rt_throttle` reads the kernel's
real-time throttling, which decides whether a busy-polling loop may run as SCHED_FIFO;
:func:`isolate_cpu` moves the other tasks off the loop's CPU for its run (:func:`restore_affinity`
puts them back); :func:`sd_notify` sends READY=1, WATCHDOG=1, STOPPING=1 to systemd
(``Type=notify``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import socket

log = logging.getLogger("eha_ctrl.loop")


def rt_throttle(proc: str = "/proc/sys/kernel") -> tuple[int, int] | None:
    """The kernel's real-time throttling as (runtime, period) [us]: SCHED_FIFO tasks get at
    most ``runtime`` of every ``period`` and are then stopped for the rest; None when it is
    off (``sched_rt_runtime_us = -1``) or cannot be read."""
    try:
        with open(os.path.join(proc, "sched_rt_runtime_us")) as fh:
            runtime = int(fh.read())
        with open(os.path.join(proc, "sched_rt_period_us")) as fh:
            period = int(fh.read())
    except (OSError, ValueError):
        return None
    return None if runtime < 0 else (runtime, period)


def polling_priority(priority: int, busy_poll: bool) -> int | None:
    """The SCHED_FIFO priority a loop should ask for: ``priority``, or None for a loop that
    polls (``busy_poll``) under the kernel's RT throttling, which would stop it for the rest
    of every throttling period (50 ms of every second by default) once its share is used
    up (a log line says so)."""
    throttle = rt_throttle() if busy_poll else None
    if throttle is None:
        return priority
    log.info("busy polling: SCHED_FIFO not asked for: the kernel's RT throttling "
             "(sched_rt_runtime_us = %d of %d) would stop a polling FIFO loop; it runs as a "
             "normal task (pin it to a CPU of its own)", *throttle)
    return None


def realtime_setup(cpu: int | None = None, priority: int | None = 50) -> list[str]:
    """SCHED_FIFO (at ``priority``; None: not asked for), mlockall and CPU affinity where
    permitted; returns what was not granted."""
    missing = []
    libc_name = ctypes.util.find_library("c")  # may fork a helper: before SCHED_FIFO
    try:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
            missing.append(f"mlockall: {os.strerror(ctypes.get_errno())}")
    except OSError as exc:
        missing.append(f"mlockall: {exc}")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except OSError as exc:
            missing.append(f"CPU affinity {cpu}: {exc}")
    if priority is None:
        return _warn(missing)
    try:  # last: a SCHED_FIFO process that forks can starve its own child
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError) as exc:
        missing.append(f"SCHED_FIFO({priority}): {exc}")
    return _warn(missing)


def isolate_cpu(cpu: int, proc: str = "/proc") -> dict[int, set[int]]:
    """Move every task (thread) that may run on ``cpu`` and on others too off ``cpu``;
    returns the moved tasks' old affinities {tid: CPUs} for :func:`restore_affinity`.

    Pinning the loop keeps it on its CPU, but not the others off it: a kernel thread or a
    process the scheduler places there takes its slice from a polling loop that runs as a
    normal task (on the 2-core VM of the benchmarks: the kernel's memory monitor
    ``kdamond``, about 1.7 ms every 0.5 s, an overrun or two each time; docs/bus.md). Tasks
    that may run on ``cpu`` alone (the per-CPU kernel threads) stay, as do those the
    kernel will not move; tasks started later inherit their parent's CPUs. A boot-time
    ``isolcpus=`` is the lasting way; this is the run-time one, undone at exit.
    """
    moved: dict[int, set[int]] = {}
    try:
        pids = [e for e in os.listdir(proc) if e.isdigit()]
    except OSError:
        return moved
    for pid in pids:
        try:
            tids = [int(t) for t in os.listdir(os.path.join(proc, pid, "task"))]
        except OSError:
            continue  # gone
        for tid in tids:
            try:
                cpus = os.sched_getaffinity(tid)
                if cpu in cpus and len(cpus) > 1:
                    os.sched_setaffinity(tid, cpus - {cpu})
                    moved[tid] = cpus
            except OSError:  # gone, or not movable (EINVAL), or not ours (EPERM)
                continue
    return moved


def restore_affinity(moved: dict[int, set[int]]) -> int:
    """Give the tasks :func:`isolate_cpu` moved their CPUs back; returns how many were."""
    n = 0
    for tid, cpus in moved.items():
        try:
            os.sched_setaffinity(tid, cpus)
            n += 1
        except OSError:  # ended meanwhile
            continue
    return n


def _warn(missing: list[str]) -> list[str]:
    for m in missing:
        log.warning("real-time set-up not granted: %s", m)
    return missing


def sd_notify(state: str) -> bool:
    """Send a systemd notification (READY=1, WATCHDOG=1, STOPPING=1); False if not under systemd."""
    addr = os.environ.get("NOTIFY_SOCKET")
    if not addr:
        return False
    if addr.startswith("@"):
        addr = "\0" + addr[1:]
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.connect(addr)
        s.sendall(state.encode())
    return True
