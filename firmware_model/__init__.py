"""Behaviour of the devices on the bus: inverter, valve driver, sensor nodes.

The numeric cores (speed loop, coil current and spool response) are compiled
functions the plant integrates at its substep; the message-level behaviour
(command timeouts, enable, faults) wraps them for the bus.
"""
