"""Model diagnosis: where a simulation and a recording differ, which physics is missing.

* :mod:`diagnosis.model` — the model interface, parameters, effects and the registry;
* :mod:`diagnosis.effects` — the library of candidate effects;
* :mod:`diagnosis.emps` — the EMPS electro-mechanical axis model (closed loop);
* :mod:`diagnosis.locate` — residuals, windows, regime table, unused-channel check;
* :mod:`diagnosis.fit` — fitting, selection and the scikit-learn-shaped estimator;
* :mod:`diagnosis.report` — plots, Markdown, TOML and JSON outputs;
* :mod:`diagnosis.cli` — ``diagnose RECORDING [--model ...]``.
"""
