"""EHA controller: four-quadrant control of an electro-hydraulic actuator.

This package is deployable alone on the controller PC: it never imports the
simulated rig (:mod:`hil`) or the device models (:mod:`firmware_model`).
"""

__version__ = "0.1.0"

# first: ``import can`` without python-can's MF4 start-up import (see the module)
from can_db import canimport as _canimport  # noqa: E402, F401
