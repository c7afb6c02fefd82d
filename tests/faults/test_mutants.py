"""The fault figures can fail: a controller that ignores stale inputs does not hold,
and a run without a fault shows neither a cause nor HOLD."""

from __future__ import annotations

import dataclasses
import math

from eha_ctrl.controller import Controller
from eha_ctrl.params import load_params
from hil.faults.matrix import evaluate, scenarios
from hil.faults.runner import run_scenario
from hil.plant.params import load_rig


class BlindController(Controller):
    """Claims every stream is fresh (a broken watchdog)."""

    def step(self, state, sensors, request, dt=None):
        s = sensors._replace(age_pressure=0.0, age_position=0.0, age_drive=0.0,
                             age_valves=0.0)
        return super().step(state, s, request, dt)


def _short(name, **kw):
    sc = next(s for s in scenarios() if s.name == name)
    return dataclasses.replace(sc, duration=1.6, reset_at=1.3, **kw)


def _run_blind(frozen_time):
    p = load_params()
    p = dataclasses.replace(p, supervisor=dataclasses.replace(p.supervisor,
                                                              frozen_time=frozen_time))
    ctl = BlindController(p)
    sc = _short("sensor_timeout")
    return evaluate(sc, run_scenario(sc, params=p, controller=ctl), p, load_rig())


def test_blind_watchdog_fails_the_timeout_case():
    # a silent stream's last values stay frozen: the frozen-stream check is a second line
    # behind the watchdog, so switch it off (10 s) to see the watchdog alone
    f = _run_blind(10.0)
    assert f.detect_k is not None  # the oracle sees the cause ...
    assert f.hold_k is None and not f.held  # ... the blind controller does not hold


def test_frozen_stream_check_backs_up_a_blind_watchdog():
    f = _run_blind(load_params().supervisor.frozen_time)
    assert f.hold_k is not None
    assert f.hold_k - f.detect_k <= round(load_params().supervisor.frozen_time / 1e-3) + 2


def test_no_fault_no_cause_no_hold():
    sc = _short("sensor_timeout", injections=())
    ctl = Controller()
    tr = run_scenario(sc, params=ctl.params, controller=ctl)
    assert not tr.visible.any() and not tr.hold.any()
    assert math.isclose(tr.x[-1] - tr.x[1000], 0.02 * 0.6, rel_tol=0.2)
