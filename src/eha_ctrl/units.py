"""Unit conversions shared by the controller, its drive backends and the device models.

One constant per conversion, so that every part converts alike (bit for bit):

>>> round(3000.0 * RPM, 6)  # [rad/s]
314.159265
"""

from __future__ import annotations

import math

#: [rad/s] per rpm (one revolution per minute)
RPM = 2.0 * math.pi / 60.0


def piston_area(bore: float) -> float:
    """Piston area [m^2] of a cylinder of ``bore`` [m].

    >>> round(piston_area(0.063) * 1e6, 1)  # [mm^2]
    3117.2
    """
    return math.pi / 4.0 * bore**2


def annulus_area(bore: float, rod: float) -> float:
    """Annulus (rod-side) area [m^2] of a cylinder of ``bore`` and ``rod`` diameter [m]."""
    return math.pi / 4.0 * (bore**2 - rod**2)
