"""Unit conversions shared by the controller, its drive backends and the device models.

One constant per conversion, so that every part converts alike (bit for bit):

>>> round(3000.0 * RPM, 6)  # [rad/s]
314.159265
"""

from __future__ import annotations

import math

#: [rad/s] per rpm (one revolution per minute)
RPM = 2.0 * math.pi / 60.0
