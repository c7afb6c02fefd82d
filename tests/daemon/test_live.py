"""Live view: the loop's observer, its bounded queue and the Foxglove stream.

The loop runs in lockstep with direct calls (:func:`hil.harness.direct.run_direct`), so
every assertion is on counts and frames, never on wall-clock times.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from eha_ctrl.cli import make_step
from eha_ctrl.io.codec import Codec
from eha_ctrl.observe import SIGNALS, LiveQueue, StepObserver, sample_of
from hil.harness.bus_runner import HostProfile
from hil.harness.direct import run_direct
from hil.plant import Plant

N = 300  # periods


def profile(n: int = N) -> HostProfile:
    t = np.arange(n) * 1e-3
    v = np.where((t > 0.03) & (t < 0.2), 0.06, 0.0)
    return HostProfile(v=v, x=np.full(n, np.nan), force=np.full(n, -20e3))


def run(observer_of: Any = None) -> tuple[list[can.Message], Any]:
    """(frames, the step) of one lockstep run; ``observer_of(step)`` -> the observer."""
    step = make_step()
    obs = observer_of(step) if observer_of is not None else None
    frames = run_direct(profile(), Plant(x0=0.1, force0=-20e3), step, observer=obs)
    return frames, step


def ctrl_frames(frames: list[can.Message]) -> list[tuple[int, bytes]]:
    """Everything the controller sent (commands and status), in order."""
    ids = {0x200, 0x210, 0x300}
    return [(m.arbitration_id, bytes(m.data)) for m in frames if m.arbitration_id in ids]


@pytest.fixture(scope="module")
def plain() -> list[can.Message]:
    return run()[0]


def test_stalled_consumer_costs_the_loop_nothing(plain: list[can.Message]) -> None:
    q = LiveQueue(maxsize=50)  # nobody ever reads it
    frames, _ = run(lambda step: StepObserver(q, step))
    assert ctrl_frames(frames) == ctrl_frames(plain)  # bit-identical commands and status
    assert q.puts == 50 and q.drops == N - 50  # the drop counter rises instead
    assert len(q) == 50


def _status_frames(frames: list[can.Message]) -> list[dict[str, Any]]:
    codec = Codec()
    sid = codec.message("CTRL_Status").frame_id
    return [codec.decode(sid, m.data)[1] for m in frames if m.arbitration_id == sid]


def test_samples_match_the_status_frames(plain: list[can.Message]) -> None:
    q = LiveQueue(maxsize=N)
    frames, _ = run(lambda step: StepObserver(q, step))
    assert ctrl_frames(frames) == ctrl_frames(plain)
    samples = [sample_of(q.get(timeout=0)) for _ in range(N)]
    _compare(samples, _status_frames(frames))


def _compare(samples: list[dict[str, Any]], status: list[dict[str, Any]]) -> None:
    codec = Codec()
    assert len(samples) == len(status) == N  # lockstep: one status frame per period
    res = codec.message("CTRL_Status").get_signal_by_name("CtrlSt_VelocityCmd").scale
    for k, (s, f) in enumerate(zip(samples, status, strict=True)):
        assert s["step"] == k
        assert s["quadrant"] == f["CtrlSt_Quadrant"]
        assert s["hold"] == f["CtrlSt_Hold"]
        assert s["phase"] == f["CtrlSt_SyncPhase"]
        assert s["limit_speed"] == f["CtrlSt_LimSpeed"]
        assert s["limit_power"] == f["CtrlSt_LimPower"]
        assert s["overruns"] == f["CtrlSt_Overruns"]
        assert abs(s["v_loop"] - f["CtrlSt_VelocityCmd"]) <= res
    assert {s["quadrant"] for s in samples} - {0}, "the run moved through a quadrant"
    assert max(s["cmd_speed"] for s in samples) > 0.0


def test_every_signal_is_documented_and_in_the_sample(plain: list[can.Message]) -> None:
    q = LiveQueue(maxsize=1)
    run(lambda step: StepObserver(q, step))
    sample = sample_of(q.get(timeout=0))
    assert list(sample) == list(SIGNALS)
    json.dumps(sample, allow_nan=False)  # valid JSON: no NaN, no infinity
    doc = (Path(__file__).parents[2] / "docs" / "live.md").read_text()
    for name in SIGNALS:
        assert f"`{name}`" in doc, name


def test_mcap_stream_matches_the_status_frames(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    from mcap.reader import make_reader

    from eha_ctrl.live import TOPIC, LiveStream

    q = LiveQueue(maxsize=N)
    stream = LiveStream(q, port=0, mcap=tmp_path / "live.mcap", epoch_ns=0).start()
    assert stream.url.startswith("ws://127.0.0.1:")
    try:
        frames, _ = run(lambda step: StepObserver(q, step))
    finally:
        stream.stop()
    assert stream.sent == N
    with open(tmp_path / "live.mcap", "rb") as f:
        msgs = [(ch.topic, m.log_time, json.loads(m.data))
                for _, ch, m in make_reader(f).iter_messages()]
    assert {t for t, _, _ in msgs} == {TOPIC}
    assert [lt for _, lt, _ in msgs] == [round(s["t"] * 1e9) for _, _, s in msgs]
    _compare([s for _, _, s in msgs], _status_frames(frames))


def test_live_without_the_extra_fails_with_one_line(tmp_path: Path) -> None:
    # a foxglove that cannot be imported, in front of the installed one
    (tmp_path / "foxglove").mkdir()
    (tmp_path / "foxglove" / "__init__.py").write_text("raise ImportError('not here')\n")
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from eha_ctrl.cli import main; "
            "sys.exit(main(['run', '--interface', 'virtual', '--channel', 'x', '--live']))")
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "eha-ctrl[live]" in lines[0], p.stderr


def test_nothing_else_imports_foxglove() -> None:
    code = ("import sys, eha_ctrl.cli, eha_ctrl.loop, eha_ctrl.observe, eha_ctrl.live, "
            "hil.harness.direct; print('foxglove' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.strip() == "False", p.stderr


def test_in_process_run_identical_with_a_sink() -> None:
    from hil.harness.closed_loop import run as closed_loop

    def go(sink: Any) -> Any:
        return closed_loop(lambda t: 0.05 if t > 0.02 else 0.0, lambda t: -10e3, 0.2,
                           x0=0.1, sink=sink)

    q = LiveQueue(maxsize=20)
    a, b = go(None), go(q)
    assert np.array_equal(a.cmd, b.cmd) and np.array_equal(a.status, b.status)
    assert q.puts == 20 and q.drops == 180


def test_replay_live_streams_the_case(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    from mcap.reader import make_reader

    from hil.suite.live import CaseOffset

    q = LiveQueue(maxsize=10)
    off = CaseOffset(q)
    frames, step = run(lambda step: StepObserver(off, step))
    off.next_case()
    assert (off.step0, off.t0) == (N, pytest.approx(N * 1e-3 + 1e-3))
    from hil.suite.cli import replay_main

    mcap = tmp_path / "replay.mcap"
    rc = replay_main(["--suite", "synthetic", "--cases", "vr_F-45kN_v+50", "--out",
                      str(tmp_path / "out"), "--live", "--live-port", "0", "--live-mcap",
                      str(mcap), "--no-progress"])
    assert rc == 0
    with open(mcap, "rb") as f:
        samples = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert [s["step"] for s in samples] == list(range(3100))  # 3.1 s at 1 kHz, none dropped
    assert 1 in {s["quadrant"] for s in samples}  # extending against the load: Q1


def test_rig_live_streams_the_true_signals(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    from mcap.reader import make_reader

    from eha_ctrl.io.tx import Transmitter
    from hil.harness.direct import DirectBus, _Hub
    from hil.harness.rig_live import TOPIC, RigLive
    from hil.harness.rig_process import RigProcess

    hub = _Hub()
    rig = RigProcess(DirectBus(hub, "rig"), Plant(x0=0.1, force0=-20e3))
    host = Transmitter(DirectBus(hub, "host"))
    hub.handlers = {"rig": rig.on_message, "host": lambda m: None}
    live = RigLive(port=None, mcap=tmp_path / "rig.mcap")
    live.start()
    rig.observer = live
    try:
        for k in range(50):
            host.send("HOST_RigForceReq", {"RigForce_Enable": 1, "RigForce_Force": -20e3})
            host.send("HOST_Sync", {"Sync_Counter": k})
            hub.pump()
    finally:
        live.stop()
    with open(tmp_path / "rig.mcap", "rb") as f:
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in make_reader(f).iter_messages()]
    assert [s["period"] for _, s in msgs] == list(range(50))
    assert {t for t, _ in msgs} == {TOPIC}
    assert msgs[-1][1]["x"] == pytest.approx(rig.plant.y[0])
    assert msgs[-1][1]["cmd_force"] == pytest.approx(-20e3)


def test_websocket_client_receives_the_stream() -> None:
    pytest.importorskip("foxglove")
    import threading
    import time

    from ws_client import WsClient

    from eha_ctrl.live import TOPIC, LiveStream

    q = LiveQueue(maxsize=N)
    stream = LiveStream(q, port=0, epoch_ns=0).start()
    got: list[dict[str, Any]] = []
    try:
        # a generous socket timeout: the run may first compile the plant
        client = WsClient("127.0.0.1", int(stream.port or 0), timeout=300.0)
        client.subscribe(TOPIC)
        until = time.monotonic() + 30.0  # the subscription is taken asynchronously
        while not stream.has_sinks() and time.monotonic() < until:
            time.sleep(0.01)
        reader = threading.Thread(target=lambda: got.extend(client.message()[1]
                                                            for _ in range(N)))
        reader.start()
        frames, _ = run(lambda step: StepObserver(q, step))
        reader.join(timeout=300)
        client.close()
    finally:
        stream.stop()
    _compare(got, _status_frames(frames))
