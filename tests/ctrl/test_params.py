"""Controller parameter file: shipped set loads; bad files name key, unit and bound."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from eha_ctrl.errors import ParamError
from eha_ctrl.paramfile import dumps, load, replace
from eha_ctrl.params import ControllerParams, default_params_path, load_params


def _data() -> dict:
    return tomllib.loads(default_params_path().read_text())


def test_shipped_parameters_load() -> None:
    p = load_params()
    assert p.period == 1e-3
    assert p.sync.rests
    assert 0.6 < p.actuator.alpha < 0.7


def test_round_trip_through_dumps(tmp_path: Path) -> None:
    p = load_params()
    f = tmp_path / "c.toml"
    f.write_text(dumps(p))
    assert load_params(f) == p


def test_unknown_key_is_named() -> None:
    d = _data()
    d["quadrant"]["ext_enter_q3"] = 1.0
    with pytest.raises(ParamError, match="unknown key 'quadrant.ext_enter_q3'"):
        load(ControllerParams, d)


def test_missing_key_is_named_with_unit() -> None:
    d = _data()
    del d["throttle"]["inflow_margin"]
    with pytest.raises(ParamError, match=re.escape("missing key 'throttle.inflow_margin' [Pa]")):
        load(ControllerParams, d)


def test_out_of_range_names_unit_and_bound() -> None:
    with pytest.raises(ParamError, match=re.escape(
            "key 'actuator.power_limit' [W]: expected 10.0 <= value <= 1000000.0, but got 5.0")):
        replace(load_params(), {"actuator.power_limit": 5.0})


def test_hysteresis_band_must_be_ordered() -> None:
    with pytest.raises(ParamError, match="ext_return_q1"):
        replace(load_params(), {"quadrant.ext_return_q1": -12e5})


def test_rest_transition_names_are_checked() -> None:
    with pytest.raises(ParamError, match="Q1>Q5"):
        replace(load_params(), {"sync.rest_transitions": ["Q1>Q5"]})
