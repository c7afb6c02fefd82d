"""The examples in docstrings run as tests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["eha_ctrl.paramfile", "hil.plant"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
