"""``python -m hil diagnose``: the diagnosis command with the simulated rig among its models.

``--model rig`` (or a rig parameter file, which has a ``[cylinder]`` table) selects
:class:`hil.rigmodel.model.RigModel`; everything else is :func:`diagnosis.cli.diagnose_main`.
"""

from __future__ import annotations

from pathlib import Path

from diagnosis.cli import BUILTIN_MODELS, ModelKind
from diagnosis.cli import diagnose_main as _diagnose_main
from diagnosis.model import Model
from hil.plant.params import default_rig_path
from hil.rigmodel.model import load_rig_model


def _load_rig(path: Path | None, drives: str) -> Model:
    return load_rig_model(path, drives=drives)


#: The model kinds ``python -m hil diagnose --model`` knows.
MODELS: dict[str, ModelKind] = {**BUILTIN_MODELS, "rig": ModelKind(_load_rig, "cylinder",
                                                                 default_rig_path())}


def diagnose_main(argv: list[str]) -> int:
    """Run the diagnosis command with the rig model available; return the exit status."""
    return _diagnose_main(argv, MODELS)
