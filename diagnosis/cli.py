"""``diagnose RECORDING [--model emps|rig|PATH] [--drives measured|commanded] [--json OUT.json]
[--report DIR] [--calibrate]``.

Exit status: 0 on success, 2 with a one-line error on stderr for bad input.
``--model PATH`` loads a model file: an EMPS model file has an ``[axis]`` table.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from diagnosis import emps
from diagnosis.model import Model
from eha_ctrl.errors import EhaError
from recordings import load


class _Usage(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, no usage dump
        raise _Usage(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="diagnose", description="Locate and explain model/recording mismatch.")
    p.add_argument("recording", help="recording file: .mat, .csv (channels with units, or a "
                   "python-can frame log), .mf4 (channels or bus logging), .blf, .asc, .log")
    p.add_argument("--model", default="emps", help="emps, rig, or a model TOML file")
    p.add_argument("--json", type=Path, help="write the JSON summary here")
    p.add_argument("--report", type=Path, help="write report.md, plots and model.toml here")
    p.add_argument("--holdout", type=float, default=0.3, help="held-out fraction at the end")
    p.add_argument("--calibrate", action="store_true",
                   help="fit the model's nominal parameters on the training part first")
    p.add_argument("--workers", type=int, default=None, help="parallel fits (default: 2)")
    p.add_argument("--drives", choices=("measured", "commanded"), default="measured",
                   help="rig models: replay the measured drive outputs (motor speed, coil "
                   "currents) or simulate the drives from the recorded commands (cmd_*)")
    return p


@dataclass(frozen=True)
class ModelKind:
    """A kind of model ``--model`` can name: its loader and the table that marks its files.

    ``load(path, drives)`` builds the model (``path=None``: the shipped nominal one);
    ``file_table`` is the TOML table a model file of this kind has (e.g. ``axis``);
    ``nominal_file`` the shipped nominal model's file (recorded in the provenance).
    """

    load: Callable[[Path | None, str], Model]
    file_table: str
    nominal_file: Path | None = None


def _load_emps(path: Path | None, drives: str) -> Model:
    return emps.load_model(path) if path is not None else emps.load_model()


#: The model kinds this package ships. Packages with models of their own (the simulated rig
#: in ``hil.rigmodel``) pass a larger table to :func:`diagnose_main`.
BUILTIN_MODELS: dict[str, ModelKind] = {"emps": ModelKind(_load_emps, "axis",
                                                           emps.NOMINAL_TOML)}


def resolve_model(spec: str, drives: str = "measured",
                  models: Mapping[str, ModelKind] | None = None) -> Model:
    """The model named by ``--model``: a name in ``models`` or a model file of one of them."""
    kinds = BUILTIN_MODELS if models is None else models
    names = ", ".join(kinds)
    if spec in kinds:
        return kinds[spec].load(None, drives)
    path = Path(spec)
    if not path.is_file():
        raise _Usage(f"--model: expected {names} or a model file, but got {spec!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise _Usage(f"{path}: expected a TOML model file, but got: {exc}") from None
    for kind in kinds.values():
        if kind.file_table in data:
            return kind.load(path, drives)
    tables = ", ".join(f"[{k.file_table}]" for k in kinds.values())
    raise _Usage(f"{path}: expected a model file with one of the tables {tables}, "
                 f"but got the tables {sorted(data)}")


def _provenance(args: argparse.Namespace, argv: list[str],
                models: Mapping[str, ModelKind] | None) -> dict[str, Any]:
    """The diagnosis's provenance: the recording and the model file (the nominal one's for
    a named model), the command line."""
    from eha_ctrl.provenance import provenance

    kinds = BUILTIN_MODELS if models is None else models
    kind = kinds.get(args.model)
    model_file = Path(args.model) if kind is None else kind.nominal_file
    files = {"recording": Path(args.recording)}
    if model_file is not None:
        files["model"] = model_file
    return provenance(files, ["python", "-m", "hil", "diagnose", *argv])


def diagnose_main(argv: list[str], models: Mapping[str, ModelKind] | None = None) -> int:
    """Run the diagnosis command; return the exit status.

    ``models``: the model kinds ``--model`` may name (default :data:`BUILTIN_MODELS`).
    """
    from diagnosis.diagnosis import diagnose
    from diagnosis.report import summary, write_json, write_report

    try:
        args = _parser().parse_args(argv)
        model = resolve_model(args.model, args.drives, models)
        rec = load(args.recording)
        d = diagnose(model, rec, holdout=args.holdout, workers=args.workers,
                     calibrate=args.calibrate)
    except _Usage as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return 2
    except EhaError as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return 2
    prov = _provenance(args, argv, models)
    if args.report:
        write_report(d, args.report, provenance=prov)
    if args.json:
        write_json(d, args.json, provenance=prov)
    s = summary(d)
    found = ", ".join(e["id"] for e in s["effects"]) or "nothing missing"
    errs = "; ".join(f"{c} {s['fit']['before'][c]:.3g} % -> {s['fit']['after'][c]:.3g} %"
                     for c in s["fit"]["before"])
    print(f"{rec.source}: {found}; NRMSE {errs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(diagnose_main(sys.argv[1:]))
