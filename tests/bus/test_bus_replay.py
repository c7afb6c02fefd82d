"""``replay --bus``: suite cases over a bus with the rig and the daemon as separate processes.

Compared with the in-process replay of the same case: the same quadrant sequence and
verdict; velocity deviations agree within what the bus's quantisation and the velocity
estimate from the measured position explain. The host variant runs on python-can's
``udp_multicast`` inside a private network namespace (loopback only; needs root), since
the host kernel has no CAN; the ``vcan`` variant runs over a real SocketCAN vcan0 in the VM.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hil.suite.cases import SYNTHETIC

#: suite cases over vcan take tens of minutes in the emulated guest: EHA_VCAN_LONG=1 runs
#: them (the same runs go over udp_multicast on the host in every test run)
LONG = pytest.mark.skipif(os.environ.get("EHA_VCAN_LONG") != "1",
                          reason="tens of minutes under emulation: EHA_VCAN_LONG=1 runs it")

CASE = "vr_F-30kN_v+100"
SHORT_TIMING = {"vr_rest": "0.1", "vr_ramp": "0.15", "vr_hold": "0.25", "vr_reversal": "0.3"}


def short_suite(tmp: Path) -> Path:
    """The synthetic suite's file with one case and shorter phases (an emulated guest is slow)."""
    lines = SYNTHETIC.read_text().splitlines()
    out, keep, in_case = [], True, False
    for line in lines:
        if line.startswith("[[case]]"):
            in_case, keep = True, False
            block: list[str] = [line]
            continue
        if in_case:
            if line.strip() == "" and block:
                if any(f'name = "{CASE}"' in b for b in block):
                    out.extend(block + [""])
                block = []
                continue
            block.append(line)
            continue
        key = line.split("=")[0].strip()
        out.append(f"{key} = {SHORT_TIMING[key]}" if key in SHORT_TIMING else line)
    if in_case and block and any(f'name = "{CASE}"' in b for b in block):
        out.extend(block)
    path = tmp / "short.toml"
    path.write_text("\n".join(out) + "\n")
    assert keep is False
    return path


def replay(args: list[str], wrap: list[str] | None = None) -> dict:
    cmd = [sys.executable, "-m", "hil", "replay", "--no-progress", *args]
    if wrap:
        cmd = [*wrap[:-1], wrap[-1] + " " + " ".join(cmd)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert r.returncode in (0, 1), r.stderr[-2000:]
    out = Path(args[args.index("--out") + 1])
    cases = json.loads((out / "summary.json").read_text())
    cases = cases if isinstance(cases, list) else cases["cases"]
    assert len(cases) == 1
    return cases[0]


def check_same(a: dict, b: dict) -> None:
    assert b["sequence"] == a["sequence"] == a["expected_sequence"]
    assert b["extra_switches"] == a["extra_switches"] == 0
    assert abs(b["peak_velocity_deviation_mm_s"] - a["peak_velocity_deviation_mm_s"]) < 8.0
    assert b["rest_s"] == pytest.approx(a["rest_s"], abs=0.03)


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("inproc")
    suite = short_suite(tmp)
    return suite, replay(["--suite", str(suite), "--workers", "1", "--out", str(tmp / "out")])


NETNS = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && "


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None
                    or os.environ.get("EHA_IN_VCAN_VM") == "1",
                    reason="needs root and unshare for a private network namespace")
def test_replay_over_udp_multicast_matches_in_process(in_process: tuple[Path, dict],
                                                      tmp_path: Path) -> None:
    suite, ref = in_process
    args = ["--suite", str(suite), "--bus", "udp_multicast:239.74.163.2", "--out",
            str(tmp_path / "bus")]
    got = replay(args, wrap=["unshare", "-n", "sh", "-c", NETNS + "exec"])  # loopback only
    check_same(ref, got)
    assert (tmp_path / "bus" / "recordings" / f"{CASE}.blf").stat().st_size > 10_000


@pytest.mark.vcan
@LONG
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 here: run scripts/test-vcan")
def test_replay_over_vcan_matches_in_process(in_process: tuple[Path, dict],
                                             tmp_path: Path) -> None:
    suite, ref = in_process
    got = replay(["--suite", str(suite), "--bus", "socketcan:vcan0", "--out",
                  str(tmp_path / "bus")])
    check_same(ref, got)


def test_power_limited_run_is_judged_alike_from_its_recording(tmp_path: Path) -> None:
    """+45 kN at +150 mm/s asks more than the drive's 6 kW: the controller limits the
    request, and CTRL_Status carries that limited velocity and the power-limit flag, so a
    run rebuilt from its recording is judged against the same request as in-process."""
    from eha_ctrl.io.codec import Codec
    from hil.suite.cases import load_suite
    from hil.suite.runner import run_case, run_case_direct, summarise
    from recordings.recorder import read_log

    case = load_suite().case("vr_F+45kN_v+150")
    ref, _ = run_case(case)
    got, _ = summarise(case, run_case_direct(case, tmp_path))
    assert ref["power_limited"] and got["power_limited"]
    assert ref["passed"] and got["passed"]
    assert got["power_shortfall_mm_s"] == pytest.approx(ref["power_shortfall_mm_s"], abs=0.5)
    codec = Codec()
    fid = codec.message("CTRL_Status").frame_id
    st = [codec.decode(m.arbitration_id, m.data)[1]
          for m in read_log(tmp_path / "recordings" / f"{case.name}.blf")
          if m.arbitration_id == fid]
    assert any(s["CtrlSt_LimPower"] for s in st)
    # the limited request stays below the 150 mm/s asked for
    assert 0.1 < max(float(s["CtrlSt_VelocityCmd"]) for s in st) < 0.149


@pytest.mark.vcan
@LONG
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 here: run scripts/test-vcan")
def test_replay_over_vcan_with_the_plant_fmu_matches_in_process(
        in_process: tuple[Path, dict], tmp_path: Path) -> None:
    """``hil rig --plant-fmu`` (the project's plant FMU behind the rig's nodes) and the
    daemon as processes over vcan0: the built-in plant's sequence and verdict."""
    pytest.importorskip("pythonfmu", reason="needs the extra 'fmu'")
    pytest.importorskip("fmpy", reason="needs the extra 'fmu'")
    from hil.plant_fmu import build

    suite, ref = in_process
    fmu = build(tmp_path / "EhaPlant.fmu")
    got = replay(["--suite", str(suite), "--bus", "socketcan:vcan0", "--plant-fmu", str(fmu),
                  "--out", str(tmp_path / "bus")])
    check_same(ref, got)
    assert got["passed"] == ref["passed"]
