"""Fault tests: the matrix is run once per session, in two worker processes."""

from __future__ import annotations

import pytest

from hil.faults.matrix import Figures, run_all


@pytest.fixture(scope="session")
def figures() -> dict[str, Figures]:
    return {f.name: f for f in run_all(processes=2)}


def pytest_collection_modifyitems(config, items):
    from pathlib import Path

    if Path("/sys/class/net/vcan0").exists():
        return
    skip = pytest.mark.skip(reason="no SocketCAN interface vcan0 here; run "
                            "scripts/test-vcan tests/faults (boots a VM with vcan0)")
    for item in items:
        if "vcan" in item.keywords and "faults" in str(item.fspath):
            item.add_marker(skip)
