"""The examples in the docstrings of the cycle, energy and sweep modules run as tests."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["hil.cycles.energy", "hil.harness.sweep", "hil.cycles.metrics", "hil.cycles.scaling"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
