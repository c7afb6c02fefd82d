"""The simulated rig as a model for the diagnosis (:mod:`diagnosis`).

* :mod:`hil.rigmodel.model` — the rig replayed from a recording (measured or commanded
  drives), its effect slots, synthetic rig recordings;
* :mod:`hil.rigmodel.make_recording` — ``python -m hil make-recording``: a recording of
  the rig in closed loop with effects switched on, in any recording format;
* :mod:`hil.rigmodel.cli` — ``python -m hil diagnose``: the diagnosis command with the rig
  among its models.

The diagnosis package is plant-agnostic and never imports the rig; this package is the
only place where the two meet.
"""
