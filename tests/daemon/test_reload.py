"""Parameter reload: the pure check, the loop hook, SIGHUP and ``eha-ctrl reload``."""

from __future__ import annotations

import logging
import math
import os
import re
import signal
from pathlib import Path

import pytest

from eha_ctrl.controller import Controller
from eha_ctrl.paramfile import dumps, replace
from eha_ctrl.params import load_params
from eha_ctrl.reload import MotionState, ParamReloader, reload_decision
from eha_ctrl.stepper import ControllerStep
from eha_ctrl.types import Phase, Request, Sensors

OLD = load_params()
SENS = Sensors(p_pist=35e5, p_rod=3e5, p_a=3e5, p_b=3e5, p_acc=3e5, x=0.1)
STALE = Request(v=0.0, age=math.inf)  # no request: HOLD


@pytest.mark.parametrize(("state", "accepted", "reason"), [
    (MotionState(hold=True, phase=Phase.HOLD, v_request=0.05, speed=100.0), True, "in HOLD"),
    (MotionState(), True, "at standstill"),
    (MotionState(phase=Phase.LIVE, v_request=0.05), False, "velocity request 0.05 m/s"),
    (MotionState(position_request=True), False, "a position request"),
    (MotionState(speed=3.0), False, "motor speed 3 rad/s"),
    (MotionState(phase=Phase.CLOSING), False, "phase CLOSING"),
])
def test_decision_table(state: MotionState, accepted: bool, reason: str) -> None:
    new = replace(OLD, {"position.kp": 9.0})
    d = reload_decision(state, OLD, new)
    assert d.accepted is accepted and reason in d.reason
    assert d.changes == (("position.kp", OLD.position.kp, 9.0, "1/s"),)


def test_no_change_and_fixed_period() -> None:
    assert reload_decision(MotionState(phase=Phase.LIVE, v_request=0.1), OLD, OLD) == (
        True, (), "no parameter changed")
    d = reload_decision(MotionState(hold=True), OLD, replace(OLD, {"period": 2e-3}))
    assert not d.accepted and d.reason.startswith("key 'period' [s]: expected 0.001")


def _file(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "controller.toml"
    p.write_text(text)
    return p


def test_reload_in_hold_takes_effect(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = _file(tmp_path, dumps(OLD))
    step = ControllerStep(load_params(path))
    rl = ParamReloader(step, path)
    for _ in range(3):
        step(SENS, STALE, 0.0)
    assert step.state.sup.hold
    new = replace(OLD, {"quadrant.filter_time": 0.016})
    path.write_text(dumps(new))
    rl.request()
    with caplog.at_level(logging.INFO, logger="eha_ctrl"):
        rl()
    assert rl.last is not None and rl.last.accepted and not rl.pending
    assert "parameter quadrant.filter_time [s]: 0.008 -> 0.016" in caplog.text
    assert step.params.quadrant.filter_time == 0.016
    # the next step runs on the new parameter: the load-pressure filter is slower
    before = step.state
    sens = Sensors(p_pist=45e5, p_rod=3e5, p_a=3e5, p_b=3e5, p_acc=3e5, x=0.1)
    _, status = step(sens, STALE, 0.0)
    p_new = Controller(new).step(before, sens, STALE)[2].p_load
    p_old = Controller(OLD).step(before, sens, STALE)[2].p_load
    assert status.p_load == p_new != p_old


def test_reload_during_motion_refused(tmp_path: Path,
                                      caplog: pytest.LogCaptureFixture) -> None:
    path = _file(tmp_path, dumps(OLD))
    step = ControllerStep(load_params(path))
    rl = ParamReloader(step, path)
    step(SENS, Request(v=0.05), 0.0)
    assert step.state.sync.phase != Phase.IDLE and not step.state.sup.hold
    path.write_text(dumps(replace(OLD, {"position.kp": 9.0})))
    with caplog.at_level(logging.INFO, logger="eha_ctrl"):
        rl.request()
        rl()
    assert rl.last is not None and not rl.last.accepted
    assert "refused: expected HOLD or standstill" in caplog.text
    assert "velocity request 0.05 m/s" in caplog.text
    assert step.params.position.kp == OLD.position.kp


def test_bad_file_rejected_and_old_params_kept(tmp_path: Path,
                                               caplog: pytest.LogCaptureFixture) -> None:
    path = _file(tmp_path, dumps(OLD))
    step = ControllerStep(load_params(path))
    rl = ParamReloader(step, path)
    step(SENS, STALE, 0.0)
    text = re.sub(r"(?m)^filter_time = .*$", "filter_time = -1.0", dumps(OLD))
    path.write_text(text)
    with caplog.at_level(logging.INFO, logger="eha_ctrl"):
        assert rl.reload() is None
    assert "reload rejected, the running parameters stay" in caplog.text
    assert "key 'quadrant.filter_time' [s]: expected" in caplog.text
    assert "but got -1.0" in caplog.text
    assert step.params == OLD


def test_sighup_marks_a_reload_and_reload_command(tmp_path: Path) -> None:
    from eha_ctrl.cli import main
    from eha_ctrl.daemon_tools import DaemonTools

    class Loop:
        between_steps = None
        observer = None

    step = ControllerStep(OLD)
    tools = DaemonTools(step, "")
    loop = Loop()
    old = signal.getsignal(signal.SIGHUP)
    tools.attach(loop)
    try:
        assert loop.between_steps is tools.reloader and loop.observer is None
        assert main(["reload", "--pid", str(os.getpid())]) == 0  # SIGHUP to ourselves
        assert tools.reloader.pending
        loop.between_steps()  # the file is read in a thread of its own
        assert not tools.reloader.pending and tools.reloader.thread is not None
        tools.reloader.thread.join()
        loop.between_steps()  # and applied before the next step
        assert tools.reloader.thread is None and tools.reloader.last is not None
        assert tools.reloader.last.reason == "no parameter changed"
    finally:
        tools.close()
    assert signal.getsignal(signal.SIGHUP) == old


def test_reload_command_errors(capsys: pytest.CaptureFixture[str]) -> None:
    from eha_ctrl.cli import main

    assert main(["reload", "--pid", "0"]) == 2
    assert "expected a process ID > 0, but got 0" in capsys.readouterr().err


def test_background_reload_of_a_bad_file(tmp_path: Path,
                                         caplog: pytest.LogCaptureFixture) -> None:
    path = _file(tmp_path, "[quadrant]\nfilter_time = 'slow'\n")
    step = ControllerStep(OLD)
    rl = ParamReloader(step, path, background=True)
    rl.request()
    with caplog.at_level(logging.INFO, logger="eha_ctrl"):
        rl()
        assert rl.thread is not None
        rl.thread.join()
        rl()
    assert rl.thread is None and rl.last is None and step.params == OLD
    assert "reload rejected, the running parameters stay" in caplog.text


def test_daemon_reloads_on_sighup(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import threading

    from eha_ctrl.cli import main

    path = _file(tmp_path, dumps(OLD))

    def change_and_signal() -> None:
        path.write_text(dumps(replace(OLD, {"position.kp": 9.0})))
        os.kill(os.getpid(), signal.SIGHUP)

    # no inputs on the bus: the daemon holds, so the reload is taken
    timer = threading.Timer(0.5, change_and_signal)
    timer.start()
    try:
        rc = main(["run", "--interface", "virtual", "--channel", f"reload-{os.getpid()}",
                   "--duration", "3", "--params", str(path)])
    finally:
        timer.join()
    err = capsys.readouterr().err
    assert rc == 0
    assert "parameter position.kp [1/s]: 8.0 -> 9.0" in err
    assert "accepted (in HOLD): 1 changed" in err
