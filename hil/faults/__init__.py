"""Faults, bad input, spoofing and load: injection, scenarios, figures, fuzz targets.

- :mod:`firmware_model.faults` injects faults into what the rig's devices send and accept
  (streams stopped, frozen, out of range, implausible, counter repeat/jump, CRC, bus-off)
  and into the plant (inverter trip, coil open circuits, accumulator leak, rig runaway);
  its :class:`~firmware_model.faults.SourceGuard` protects the drives against a second
  sender of their command frames.
- :mod:`.guard` is the same guard on the controller's side (a ``BusIO`` wrapper).
- :mod:`.runner` runs one scenario with the real DBC frames by direct calls, deterministic;
  :mod:`.matrix` holds every scenario and evaluates detection, drift, pressure and return
  to service (``bench/faults.py`` prints the matrix).
- :mod:`.kill` kills the daemon with SIGKILL under load, with real processes on a bus.
- :mod:`.fuzz` holds the fuzz targets (``tests/fuzz`` small, ``bench/fuzz.py`` at scale).
"""
