"""Which SocketCAN interfaces the vcan tests use (override with environment variables)."""

from __future__ import annotations

import os
from pathlib import Path

CHANNEL = os.environ.get("EHA_VCAN_CHANNEL", "vcan0")
REPLAY_CHANNEL = os.environ.get("EHA_VCAN_REPLAY_CHANNEL", "vcan1")


def have_iface(name: str) -> bool:
    """True if a network interface ``name`` exists here."""
    return Path("/sys/class/net", name).exists()
