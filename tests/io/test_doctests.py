"""The examples in the I/O modules' docstrings run."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["can_db", "eha_ctrl.io", "eha_ctrl.io.codec", "eha_ctrl.io.e2e", "eha_ctrl.io.store",
           "eha_ctrl.io.busload", "eha_ctrl.io.host"]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0
