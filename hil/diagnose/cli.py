"""``diagnose RECORDING [--model emps|rig|PATH] [--drives measured|commanded] [--json OUT.json]
[--report DIR] [--calibrate]``.

Exit status: 0 on success, 2 with a one-line error on stderr for bad input.
``--model PATH`` loads a model file: an EMPS model file has an ``[axis]`` table.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import NoReturn

from eha_ctrl.errors import EhaError
from hil.diagnose import emps
from hil.diagnose.model import Model
from hil.recordings import load


class _Usage(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, no usage dump
        raise _Usage(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="diagnose", description="Locate and explain model/recording mismatch.")
    p.add_argument("recording", help="recording file (.mat EMPS, .csv with units, .mf4)")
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


def resolve_model(spec: str, drives: str = "measured") -> Model:
    """The model named by ``--model`` (``drives``: see ``hil.diagnose.rig``)."""
    if spec == "emps":
        return emps.load_model()
    if spec == "rig":
        from hil.diagnose.rig import load_rig_model

        return load_rig_model(drives=drives)
    path = Path(spec)
    if not path.is_file():
        raise _Usage(f"--model: expected emps, rig or a model file, but got {spec!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise _Usage(f"{path}: expected a TOML model file, but got: {exc}") from None
    if "axis" in data:
        return emps.load_model(path)
    from hil.diagnose.rig import load_rig_model

    return load_rig_model(path, drives=drives)


def diagnose_main(argv: list[str]) -> int:
    """Run the diagnosis command; return the exit status."""
    from hil.diagnose.diagnosis import diagnose
    from hil.diagnose.report import summary, write_json, write_report

    try:
        args = _parser().parse_args(argv)
        model = resolve_model(args.model, args.drives)
        rec = load(args.recording)
        d = diagnose(model, rec, holdout=args.holdout, workers=args.workers,
                     calibrate=args.calibrate)
    except _Usage as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return 2
    except EhaError as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return 2
    if args.report:
        write_report(d, args.report)
    if args.json:
        write_json(d, args.json)
    s = summary(d)
    found = ", ".join(e["id"] for e in s["effects"]) or "nothing missing"
    errs = "; ".join(f"{c} {s['fit']['before'][c]:.3g} % -> {s['fit']['after'][c]:.3g} %"
                     for c in s["fit"]["before"])
    print(f"{rec.source}: {found}; NRMSE {errs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(diagnose_main(sys.argv[1:]))
