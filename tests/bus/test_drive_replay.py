"""Suite cases over SocketCAN with the real-drive protocols on drive buses of their own.

``replay --bus socketcan:vcan0 --drive-bus socketcan:vcan1 --valve-bus socketcan:vcan2
--inverter cia402 --valves mapped``: the daemon and the rig as processes, the project's
frames on vcan0, the CiA 402 inverter on vcan1, the mapped valve driver on vcan2.
Compared with the project's own protocol in lockstep (``--bus direct``: the frames any
bus gives, decoded like a recording): the same quadrant sequences and verdicts, metrics
within what the drive protocols' resolution and timing explain (DC link values every
10th SYNC in TPDO2, 0.1 rpm, 1 mA).

Runs in the vcan VM (scripts/test-vcan tests/bus). Every run: the rig and the daemon as
processes over vcan0..vcan2 for a short motion in lockstep, every stream equal to the
one-hub direct run's. With ``EHA_VCAN_LONG=1`` (tens of minutes under emulation) also two
suite cases with shortened phases through ``hil replay``, Q1->Q4 and Q3->Q2 (all four
quadrants, two rests), side by side, the second on vcan3..vcan5.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.suite.cases import SYNTHETIC

CASES = ("vr_F-30kN_v+100", "vr_F+15kN_v-50")
SHORT_TIMING = {"vr_rest": "0.1", "vr_ramp": "0.15", "vr_hold": "0.25", "vr_reversal": "0.3"}
#: metric -> largest accepted |drives - own| (absolute; energies: relative to own)
TOLERANCE = {
    "peak_velocity_deviation_mm_s": 1.0, "rms_velocity_deviation_mm_s": 0.3,
    "settling_time_s": 0.003, "rest_s": 0.003, "min_abs_pressure_bar": 0.05,
    "peak_pressure_bar": 0.5,
}
ENERGY_REL = {"energy_electric_J": 0.01, "energy_loss_J": 0.02}

pytestmark = [pytest.mark.vcan,
              pytest.mark.skipif(not all(os.path.exists(f"/sys/class/net/vcan{i}")
                                         for i in range(3 * len(CASES))),
                                 reason="no vcan0..vcan5 here: run scripts/test-vcan")]


def short_suite(tmp: Path, names: tuple[str, ...] = CASES) -> Path:
    """The synthetic suite's file with only ``names`` and shorter phases."""
    out: list[str] = []
    blocks: list[list[str]] = []
    for line in SYNTHETIC.read_text().splitlines():
        if line.startswith("[[case]]"):
            blocks.append([line])
        elif blocks:
            blocks[-1].append(line)
        else:
            key = line.split("=")[0].strip()
            out.append(f"{key} = {SHORT_TIMING[key]}" if key in SHORT_TIMING else line)
    kept = [b for b in blocks if any(f'name = "{n}"' in ln for n in names for ln in b)]
    assert len(kept) == len(names)
    path = tmp / "short.toml"
    path.write_text("\n".join(out + [ln for b in kept for ln in b]) + "\n")
    return path


def start_replay(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hil", "replay", "--no-progress", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def finish_replay(proc: subprocess.Popen[str], out: Path) -> dict[str, dict]:
    _, err = proc.communicate(timeout=1200)
    assert proc.returncode in (0, 1), err[-3000:]
    cases = json.loads((out / "summary.json").read_text())
    cases = cases if isinstance(cases, list) else cases["cases"]
    return {c["case"]: c for c in cases}


def compare(own: dict, drv: dict) -> list[str]:
    """What differs beyond the protocols' resolution and timing ([] = nothing)."""
    bad = []
    for k in ("sequence", "extra_switches", "passed", "error"):
        if own[k] != drv[k]:
            bad.append(f"{k}: own {own[k]!r}, drives {drv[k]!r}")
    for k, tol in TOLERANCE.items():
        a, b = own[k], drv[k]
        if (a is None) != (b is None) or (a is not None and abs(b - a) > tol):
            bad.append(f"{k}: own {a}, drives {b} (tolerance {tol})")
    for k, rel in ENERGY_REL.items():
        a, b = own[k], drv[k]
        if abs(b - a) > rel * max(abs(a), 1.0):
            bad.append(f"{k}: own {a}, drives {b} (tolerance {rel:.0%})")
    return bad


N = 150  # periods of the lockstep run


def test_drive_processes_on_their_vcan_buses_give_the_direct_frames(tmp_path: Path) -> None:
    """CiA 402 inverter on vcan1, mapped valve driver on vcan2, the project's frames on
    vcan0; the daemon first (its CiA 402 start-up waits for the drive's boot-up)."""
    from eha_ctrl.cli import make_step
    from eha_ctrl.io.bus import open_bus
    from eha_ctrl.io.codec import Codec
    from hil.harness.bus_runner import BusRunner, HostProfile
    from hil.harness.direct import DriveSetup, daemon_toml, run_direct
    from hil.harness.processes import rig_and_daemon
    from hil.plant import Plant
    from recordings.recorder import Recorder, read_log

    drives = DriveSetup(inverter="cia402", valves="mapped")
    t = np.arange(N) * 1e-3
    prof = HostProfile(v=np.where(t > 0.05, 0.03, 0.0), x=np.full(N, np.nan),
                       force=np.full(N, -20e3))
    ref = run_direct(prof, Plant(x0=0.1, force0=-20e3), make_step(), drives=drives)
    cfg = tmp_path / "daemon.toml"
    cfg.write_text(daemon_toml({
        "interface": "socketcan", "channel": "vcan0", "lockstep": True, "period": 1e-3,
        "startup_timeout": 600.0, **drives.daemon_settings(),
        "drive_interface": "socketcan", "drive_channel": "vcan1",
        "valve_interface": "socketcan", "valve_channel": "vcan2"}))
    ctl = ["-m", "eha_ctrl.cli", "run", "--config", str(cfg), "--max-steps", str(N)]
    rig = ["-m", "hil", "rig", "--interface", "socketcan", "--channel", "vcan0",
           "--drive-interface", "socketcan", "--drive-channel", "vcan1",
           "--valve-interface", "socketcan", "--valve-channel", "vcan2", "--lockstep",
           "--x0", "0.1", "--force0", "-20000", "--max-periods", str(N), *drives.rig_args()]
    with rig_and_daemon(rig, ctl, daemon_first=True):
        buses = [open_bus("socketcan", f"vcan{i}", fd=True) for i in range(3)]
        rec = Recorder(tmp_path / "run.blf")
        try:
            assert BusRunner(buses[0], listeners=[rec], answer_timeout=120.0,
                             drive_bus=buses[1], valve_bus=buses[2],
                             answer=drives.answer(Codec())).run(prof) == N
        finally:
            rec.stop()
            for b in buses:
                b.shutdown()
    got: dict[int, list[bytes]] = {}
    want: dict[int, list[bytes]] = {}
    for msgs, out in ((read_log(tmp_path / "run.blf"), got), (ref, want)):
        for m in msgs:
            out.setdefault(m.arbitration_id, []).append(bytes(m.data))
    for fid in (0x185, 0x285, 0x205, 0x300, 0x230, 0x0CEF8027, 0x0CFF2080):
        assert got.get(fid) == want[fid], hex(fid)


@pytest.mark.skipif(os.environ.get("EHA_VCAN_LONG") != "1",
                    reason="tens of minutes under emulation: EHA_VCAN_LONG=1 runs it")
def test_drives_on_their_buses_give_the_own_protocols_sequences_and_metrics(
        tmp_path: Path) -> None:
    from hil.suite.cases import load_suite
    from hil.suite.runner import run_cases_over_bus

    suite = short_suite(tmp_path)
    # one lockstep run per case, side by side on their own vcan sets (the guest is slow)
    runs: list[tuple[subprocess.Popen[str], Path]] = []
    try:
        for i, name in enumerate(CASES):
            (tmp_path / name).mkdir()
            one = short_suite(tmp_path / name, (name,))
            out = tmp_path / "drives" / name
            bus, dbus, vbus = (f"socketcan:vcan{3 * i + k}" for k in range(3))
            runs.append((start_replay(["--suite", str(one), "--bus", bus, "--drive-bus", dbus,
                                       "--valve-bus", vbus, "--inverter", "cia402",
                                       "--valves", "mapped", "--out", str(out)]), out))
        # meanwhile the reference in this process: --bus direct
        own = {m["case"]: m for m, _ in run_cases_over_bus(load_suite(suite).cases, "direct",
                                                            tmp_path / "own", progress=False)}
        drv: dict[str, dict] = {}
        for proc, out in runs:
            drv.update(finish_replay(proc, out))
    finally:
        for proc, _ in runs:
            if proc.poll() is None:
                proc.kill()
    assert sorted(own) == sorted(drv) == sorted(CASES)
    for name in CASES:
        assert own[name]["sequence"] == own[name]["expected_sequence"], name
        assert compare(own[name], drv[name]) == [], name
    rec = tmp_path / "drives" / CASES[0] / "recordings" / f"{CASES[0]}.blf"
    from recordings.drives import decode_frames
    from recordings.recorder import read_log

    frames = read_log(rec)
    assert {0x185, 0x205, 0x0CEF8027, 0x0CFF2080} <= {m.arbitration_id for m in frames}
    # each on its bus: vcan0 the project's, vcan1 the inverter's, vcan2 the valve driver's
    chan = {m.arbitration_id: m.channel for m in frames}
    assert (chan[0x230], chan[0x185], chan[0x205], chan[0x0CEF8027]) == (0, 1, 1, 2)
    ch = decode_frames(frames)
    # the drive channels come from the TPDOs and the vendor frames
    assert (ch["u_dc"][10:] > 40.0).all() and (abs(ch["speed"]) > 10.0).any()
