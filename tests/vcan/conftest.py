"""vcan tests: need a real SocketCAN vcan0 (scripts/test-vcan provides one in a VM)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

# the round-trip cases are shared with tests/io (same scenario, other bus)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "io"))

from vcan_env import CHANNEL, have_iface  # noqa: E402


def pytest_collection_modifyitems(config, items):
    if have_iface(CHANNEL):
        return
    skip = pytest.mark.skip(
        reason=f"no SocketCAN interface {CHANNEL} here; run scripts/test-vcan "
        "(boots a VM with vcan0 when the kernel has no CAN)"
    )
    for item in items:
        if "vcan" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def can_utils():
    missing = [t for t in ("candump", "cansend", "canplayer") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"can-utils missing: {missing} (apt-get install can-utils)")


@pytest.fixture(scope="session")
def codec():
    from eha_ctrl.io.codec import Codec

    return Codec()
