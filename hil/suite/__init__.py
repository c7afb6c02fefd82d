"""The synthetic velocity/force reversal suite (paper 002, Fig. 3.2).

* :mod:`hil.suite.cases` — the cases and their timing (``synthetic.toml``, and its generator);
* :mod:`hil.suite.runner` — cases run in-process on a process pool, over a bus or by direct
  calls, each summarised as metrics and plot traces;
* :mod:`hil.suite.metrics` — the metrics of one case and its verdict against the criteria;
* :mod:`hil.suite.report` — ``report.md``, ``summary.json`` and one figure per group;
* :mod:`hil.suite.leads` — the speed-lead sweep that chose the controller's sync leads;
* :mod:`hil.suite.cli` — ``python -m hil replay`` (``tune-leads`` is in :mod:`hil.suite.leads`).
"""
