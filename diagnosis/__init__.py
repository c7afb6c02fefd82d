"""Model diagnosis: where a simulation and a recording differ, which physics is missing.

* :mod:`diagnosis.model` — the model interface, parameters, effects and the registry;
* :mod:`diagnosis.effects` — the library of candidate effects;
* :mod:`diagnosis.emps` — the EMPS electro-mechanical axis model (closed loop);
* :mod:`diagnosis.locate` — residuals, windows, regime table, unused-channel check;
* :mod:`diagnosis.fit` — the problem (split, weights), one fit and the screening step;
* :mod:`diagnosis.selection` — the selection rule over all fits;
* :mod:`diagnosis.diagnosis` — one diagnosis run and the scikit-learn-shaped estimator;
* :mod:`diagnosis.report` — plots, Markdown, TOML and JSON outputs;
* :mod:`diagnosis.cli` — ``diagnose RECORDING [--model ...]``.
"""

import can_db.canimport  # noqa: F401  (first: python-can without its MF4 start-up import)
