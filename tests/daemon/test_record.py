"""``eha-ctrl run --record``: the daemon's black box, and that it diagnoses directly.

The daemon runs in this process (its ``main``, in lockstep) against the rig and a host on
python-can ``virtual`` in threads, like ``tests/bus/test_lockstep.py``; the host records
the bus as ``replay --bus`` does. The rig's truth has 300 N more Coulomb friction than the
model: the daemon's recording must give the same diagnosis as the CSV of the same run.
"""

from __future__ import annotations

import itertools
import json
import os
import threading
import time
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from eha_ctrl import blackbox
from eha_ctrl.cli import main
from hil.harness.bus_runner import BusRunner
from hil.harness.rig_process import RigProcess
from hil.plant import Plant
from hil.rigmodel.make_recording import truth_rig
from hil.suite.cases import load_suite
from hil.suite.runner import host_profile
from recordings import load
from recordings.csvfile import to_csv_text
from recordings.recorder import Recorder, read_log

CASE = "vr_F-30kN_v+100"
FC = 300.0  # [N] the truth's extra Coulomb friction
#: the frames of the own protocol every period carries (host, rig, controller)
IDS = {0x080, 0x100, 0x110, 0x180, 0x200, 0x210, 0x220, 0x230, 0x300, 0x400, 0x410}
#: the controller's command frames, sent three times more at its exit (HOLD)
COMMAND_IDS = {0x100, 0x110}
RIG_STATE = 0x410
_RUNS = itertools.count()


def _run(tmp_path: Path, record: Path, *, periods: int | None = None,
         extra: tuple[str, ...] = ()) -> tuple[int, Path, dict[str, Any]]:
    """One lockstep run: (daemon exit status, the host's recording, the daemon's stats)."""
    case = load_suite().case(CASE)
    prof = host_profile(case)
    n = len(prof) if periods is None else periods
    rig_params, _ = truth_rig({"coulomb_friction": {"Fc": FC}})
    # a name not ending in digits: log writers take trailing digits for a channel number
    ch = f"record-{os.getpid()}-{next(_RUNS)}-{record.suffix[1:]}"
    buses = [can.Bus(interface="virtual", channel=ch, fd=True) for _ in range(2)]
    rig = RigProcess(buses[0], Plant(rig_params, x0=case.spec.x0, force0=case.force(0.0)))
    host_log = tmp_path / f"host-{record.suffix[1:]}.blf"
    rec = Recorder(host_log)
    runner = BusRunner(buses[1], listeners=[rec], answer_timeout=60.0)
    failure: list[BaseException] = []

    def host() -> None:
        from can.interfaces.virtual import channels

        try:
            while len(channels.get(ch, [])) < 3:  # the daemon's bus is open
                time.sleep(0.01)
            runner.run(prof if periods is None else _head(prof, n))
        except BaseException as exc:  # reported by the test
            failure.append(exc)

    # the rig waits as long as the host does: a loaded machine may stall the host for seconds
    threads = [threading.Thread(target=rig.run_lockstep, kwargs={"idle_timeout": 60}),
               threading.Thread(target=host)]
    for th in threads:
        th.start()
    stats = tmp_path / f"stats-{record.suffix[1:]}.json"
    try:
        rc = main(["run", "--interface", "virtual", "--channel", ch, "--lockstep",
                   "--max-steps", str(n), "--record", str(record), "--stats", str(stats),
                   *extra])
    finally:
        threads[1].join(timeout=120)
        rig.stop_event.set()
        threads[0].join()
        rec.stop()
        for b in buses:
            b.shutdown()
    assert not failure, failure
    return rc, host_log, json.loads(stats.read_text()) if stats.exists() else {}


def tmp_names(f: Path) -> list[Path]:
    return list(f.parent.glob(f".{f.stem}.tmp*"))


def _head(prof: Any, n: int) -> Any:
    from hil.harness.bus_runner import HostProfile

    return HostProfile(v=prof.v[:n], x=prof.x[:n], force=prof.force[:n])


def _frames(path: Path) -> dict[int, list[bytes]]:
    """The own protocol's frames of a log by ID (the order between senders depends on the
    threads; each sender's own order does not)."""
    msgs = read_log(path)
    return {i: [bytes(m.data) for m in msgs if m.arbitration_id == i] for i in sorted(IDS)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path, dict]]:
    """suffix -> (the daemon's recording, the host's recording, the daemon's stats)."""
    tmp = tmp_path_factory.mktemp("record")
    out = {}
    for suffix in (".blf", ".mf4"):
        f = tmp / f"daemon{suffix}"
        rc, host_log, stats = _run(tmp, f)
        assert rc == 0
        out[suffix] = (f, host_log, stats)
    return out


@pytest.mark.parametrize("suffix", [".blf", ".mf4"])
def test_record_holds_every_frame_sent_and_received(runs: dict, suffix: str) -> None:
    f, host_log, stats = runs[suffix]
    assert f.is_file() and not list(tmp_names(f))  # no temporary file or journal left
    mine, host = _frames(f), _frames(host_log)
    for i in IDS:  # the host saw the same frames, bit for bit
        # the daemon sends HOLD at its exit; a RIG_State after its last step it does not read
        extra = 3 if i in COMMAND_IDS else 0
        short = 1 if i == RIG_STATE else 0
        assert len(host[i]) + extra - short <= len(mine[i]) <= len(host[i]) + extra, hex(i)
        k = min(len(mine[i]), len(host[i]))
        assert k > 0 and mine[i][:k] == host[i][:k], hex(i)
    rec = stats["record"]
    assert rec["file"] == str(f) and rec["dropped"] == 0 and rec["error"] is None
    assert rec["frames"] == len(read_log(f)) > 10 * stats["steps"] * 0.9


def test_record_loads_as_the_channels_of_the_host_recording(runs: dict) -> None:
    a, b = load(runs[".blf"][0]), load(runs[".blf"][1])
    c = load(runs[".mf4"][0])
    assert a.n == b.n == c.n == runs[".blf"][2]["steps"]
    assert a.names == b.names == c.names
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        np.testing.assert_array_equal(a[name], c[name], err_msg=name)
    assert a.unit("p_pist") == "Pa" and a.unit("x") == "m" and a.unit("cmd_speed") == "rad/s"


def test_record_diagnoses_like_the_csv_of_the_same_run(runs: dict, tmp_path: Path) -> None:
    from diagnosis.diagnosis import diagnose
    from hil.rigmodel.model import load_rig_model

    csv = tmp_path / "run.csv"  # the run's channels as the project's CSV
    csv.write_text(to_csv_text(load(runs[".blf"][1])))
    model = load_rig_model(drives="measured")
    got = {}
    for path in (csv, runs[".blf"][0], runs[".mf4"][0]):
        d = diagnose(model, load(path), candidates=["coulomb_friction", "force_offset"],
                     max_effects=1, workers=1)
        got[path.suffix] = d
    ref = got[".csv"]
    assert [e["id"] for e in ref.effects] == ["coulomb_friction"]
    fc = ref.effects[0]["params"]["Fc"]["value"]
    assert fc == pytest.approx(FC, rel=0.15)
    for suffix in (".blf", ".mf4"):
        e = got[suffix].effects
        assert [x["id"] for x in e] == ["coulomb_friction"], suffix
        assert e[0]["params"]["Fc"]["value"] == pytest.approx(fc, rel=0.01), suffix
    names = {u["name"] for u in got[".blf"].unused_channels}
    assert "CTRL_Status.CtrlSt_Overruns" in names and "p_pist" not in names


def test_a_full_queue_drops_and_counts_and_the_loop_goes_on(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    real = blackbox.BlackBox._drain

    def slow(self: blackbox.BlackBox) -> None:  # a writer far behind the loop
        time.sleep(0.5)
        real(self)

    monkeypatch.setattr(blackbox, "QUEUE_FRAMES", 20)
    monkeypatch.setattr(blackbox.BlackBox, "_drain", slow)
    f = tmp_path / "small.asc"
    rc, host_log, stats = _run(tmp_path, f, periods=300)
    assert rc == 0 and stats["steps"] == 300
    rec = stats["record"]
    assert rec["dropped"] > 0 and rec["frames"] > 0
    # every frame the host saw, and the daemon's HOLD at its exit, kept or counted (less a
    # RIG_State the rig may send after the daemon's last step)
    handled = rec["frames"] + rec["dropped"]
    assert 0 <= len(read_log(host_log)) + 3 * len(COMMAND_IDS) - handled <= 1
    assert len(read_log(f)) == rec["frames"]  # the file is complete, what was kept of it


@pytest.mark.parametrize("suffix", [".asc", ".log", ".csv"])
def test_text_formats_diagnose_the_same_channels(tmp_path: Path, suffix: str) -> None:
    f = tmp_path / f"d{suffix}"
    rc, host_log, stats = _run(tmp_path, f, periods=400)
    assert rc == 0
    a, b = load(f), load(host_log)
    assert a.n == b.n == 400 and a.names == b.names
    for name in a.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-9, err_msg=name)


def test_bad_record_file_exits_2_naming_it(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "run.parquet"
    assert main(["run", "--interface", "virtual", "--channel", "x", "--lockstep",
                 "--record", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and ".blf" in err[0]
    assert not bad.exists()
    nodir = tmp_path / "file"
    nodir.write_text("")
    target = nodir / "run.blf"  # a directory that is a file
    assert main(["run", "--interface", "virtual", "--channel", "x", "--lockstep",
                 "--record", str(target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(target) in err[0]


def test_nothing_half_written_under_the_target_name(tmp_path: Path) -> None:
    f = tmp_path / "live.blf"
    box = blackbox.BlackBox(f)
    box.add(can.Message(arbitration_id=0x230, data=bytes(8), is_extended_id=False))
    time.sleep(3 * blackbox.WRITER_POLL)
    assert not f.exists() and blackbox.temporary_path(f).exists()  # while running
    assert box.close()["frames"] == 1
    assert f.exists() and not blackbox.temporary_path(f).exists()
    assert len(read_log(f)) == 1
