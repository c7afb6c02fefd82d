"""Model diagnosis: where a simulation and a recording differ, which physics is missing.

* :mod:`hil.diagnose.model` — the model interface, parameters, effects and the registry;
* :mod:`hil.diagnose.effects` — the library of candidate effects;
* :mod:`hil.diagnose.emps` — the EMPS electro-mechanical axis model (closed loop);
* :mod:`hil.diagnose.locate` — residuals, windows, regime table, unused-channel check;
* :mod:`hil.diagnose.fit` — fitting, selection and the scikit-learn-shaped estimator;
* :mod:`hil.diagnose.report` — plots, Markdown, TOML and JSON outputs;
* :mod:`hil.diagnose.cli` — ``diagnose RECORDING [--model ...]``.
"""
