"""The examples in the drive modules' docstrings run."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["eha_ctrl.drives.cia402_config", "eha_ctrl.drives.cia402_power",
                                  "firmware_model.cia402"])
def test_docstring_examples(name: str) -> None:
    res = doctest.testmod(importlib.import_module(name))
    assert res.attempted > 0 and res.failed == 0
