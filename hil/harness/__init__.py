"""Harnesses that run the controller against the simulated rig.

In one process:

* :mod:`hil.harness.closed_loop` — controller and plant stepped together, one call per period;
* :mod:`hil.harness.direct` — the host, controller and rig nodes exchanging real frames through
  direct calls in lockstep (bit-identical to a run over a bus);
* :mod:`hil.harness.sweep` — a function mapped over a grid on local processes or a Dask cluster.

Over a bus:

* :mod:`hil.harness.processes` — the one launcher of the rig and daemon processes;
* :mod:`hil.harness.rig_process` — ``python -m hil rig``: the simulated rig as a bus process;
* :mod:`hil.harness.bus_runner` — the host side in lockstep: SYNC, requests, waiting for answers;
* :mod:`hil.harness.bus_replay` — suite cases replayed over a bus against the rig and daemon
  processes, and results rebuilt from the recording.
"""
