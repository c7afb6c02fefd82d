"""The examples in the controller's docstrings run as tests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "eha_ctrl.params", "eha_ctrl.quadrant", "eha_ctrl.boundaries", "eha_ctrl.throttle",
    "eha_ctrl.speed_sync", "eha_ctrl.supervisor", "eha_ctrl.position", "eha_ctrl.controller",
    "eha_ctrl.tuning", "eha_ctrl.units",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
