"""Behaviour of the devices on the bus: inverter, valve driver, sensor nodes.

* :mod:`firmware_model.slots` — the contract between the plant and the devices: the index
  layout of the plant's flat state, command, measurement and fault arrays;
* :mod:`firmware_model.inverter`, :mod:`firmware_model.valve_driver` — the numeric cores
  (speed loop and limits, coil current and spool response), compiled functions the plant
  integrates at its device rate;
* :mod:`firmware_model.nodes` — the bus nodes of the simulated drives and sensors in the
  project's own protocol (command timeouts, enable, E2E checks);
* :mod:`firmware_model.cia402`, :mod:`firmware_model.mapped_valve` — the same drives speaking
  CANopen CiA 402 and a vendor valve protocol mapped through a DBC;
* :mod:`firmware_model.faults` — message and node faults injected between plant and bus.

The plant (:mod:`hil.plant`) imports these models; they never import the plant.
"""

import can_db.canimport  # noqa: F401  (first: python-can without its MF4 start-up import)

# before any compiled function of the plant or firmware is defined: where numba caches them
import firmware_model.jitcache  # noqa: E402, F401
