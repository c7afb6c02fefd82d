"""Benchmark: a full diagnosis of the EMPS recording; JSON with wall times on the last line.

    python bench/diagnose.py [PATH_TO_DATA_EMPS.mat] [--rig-seconds 20] [--no-rig]

Prints progress and findings on stderr and, as its last stdout line, a JSON object with
``emps_wall_s`` (calibrated nominal model, all candidate effects, up to 3 effects
combined, 2 workers) and the figures found, and ``rig_wall_s``: a diagnosis with the rig
model (replay of the simulated rig, every supported effect, up to pairs) of a 20 s
(``--rig-seconds``) synthetic rig recording in which the Coulomb friction is 300 N higher
than the model's.
``--no-rig`` skips the rig part (``rig_wall_s`` is then omitted, as said on stderr).

The evaluation set (:mod:`hil.rigmodel.evalset`: clean recordings, single effects, pairs
and truths outside the library, seeds no test uses) is diagnosed with the whole library,
up to pairs; ``eval_right_set_pct``, ``eval_param_within_15_pct``, ``eval_clean_claims``,
``eval_unexplained_reported_pct`` and ``eval_wall_s`` report it (and
``eval_right_set_among_equals_pct``: the true set named or listed as equally supported,
see :func:`hil.rigmodel.evalset.rates`), each recording's verdict
goes to stderr. ``--no-evaluation`` skips it; ``--evaluation-only`` runs nothing else;
``--evaluation-match TEXT`` runs only the recordings whose name holds TEXT (e.g.
``acquired``). The same figures over the acquired recordings alone (a truth that is not
the model's run) are given as ``eval_acquired_*``.
``--tuning-only`` runs the tuning set instead (:data:`hil.rigmodel.evalset.TUNING`: the
same recordings on other seeds with every effect 25 % larger, the set the selection rule's
margins are chosen on) and reports the same figures as ``tune_*``; ``--evaluation-match``
applies to it too.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from diagnosis.diagnosis import diagnose  # noqa: E402
from diagnosis.emps import load_model  # noqa: E402
from recordings import from_emps_mat  # noqa: E402

DEFAULT = Path("/work/shared/data/emps/DATA_EMPS.mat")


def main(argv: list[str]) -> int:
    with_rig = "--no-rig" not in argv
    with_eval = "--no-evaluation" not in argv
    match = ""
    if "--evaluation-match" in argv:
        i = argv.index("--evaluation-match")
        match = argv[i + 1]
        del argv[i:i + 2]
    if "--evaluation-only" in argv:
        print(json.dumps(_evaluation(match)))
        return 0
    if "--tuning-only" in argv:
        print(json.dumps(_evaluation(match, tuning=True)))
        return 0
    argv = [a for a in argv if a not in ("--no-rig", "--no-evaluation")]
    rig_seconds = 20.0
    if "--rig-seconds" in argv:
        i = argv.index("--rig-seconds")
        rig_seconds = float(argv[i + 1])
        del argv[i:i + 2]
    path = Path(argv[0]) if argv else DEFAULT
    if not path.is_file():
        print(f"bench: error: expected the EMPS file at {path}, but it does not exist",
              file=sys.stderr)
        return 2
    model = load_model()
    rec = from_emps_mat(path)
    t0 = time.perf_counter()
    d = diagnose(model, rec, calibrate=True)
    wall = time.perf_counter() - t0
    found = {e["id"]: {k: v["value"] for k, v in e["params"].items()} for e in d.effects}
    print(f"found: {found}", file=sys.stderr)
    out: dict[str, object] = {
        "emps_wall_s": round(wall, 2),
        "emps_effects": sorted(found),
        "emps_Fc_N": found.get("coulomb_friction", {}).get("Fc"),
        "emps_offset_N": found.get("force_offset", {}).get("F0"),
        "emps_qm_nrmse_before_pct": d.before.errors["qm"],
        "emps_qm_nrmse_after_pct": d.after.errors["qm"],
        "emps_vir_nrmse_before_pct": d.before.errors["vir"],
        "emps_vir_nrmse_after_pct": d.after.errors["vir"],
    }
    if with_rig:
        out.update(_rig(rig_seconds))
    else:
        print("rig_wall_s omitted: --no-rig", file=sys.stderr)
    if with_eval:
        out.update(_evaluation(match))
    else:
        print("evaluation set omitted: --no-evaluation", file=sys.stderr)
    print(json.dumps(out))
    return 0


def _rig(seconds: float) -> dict[str, object]:
    from hil.rigmodel.model import load_rig_model, synthesise_rig

    model = load_rig_model()
    fc = model.rig.friction.coulomb_pos
    rec = synthesise_rig({"friction.coulomb_pos": fc + 300.0,
                          "friction.coulomb_neg": fc + 300.0}, duration=seconds, seed=3)
    t0 = time.perf_counter()
    d = diagnose(model, rec, max_effects=2)
    wall = time.perf_counter() - t0
    found = {e["id"]: {k: v["value"] for k, v in e["params"].items()} for e in d.effects}
    print(f"rig found: {found} (hidden: coulomb_friction Fc = 300 N)", file=sys.stderr)
    return {"rig_wall_s": round(wall, 2), "rig_recording_s": seconds,
            "rig_effects": sorted(found),
            "rig_Fc_N": found.get("coulomb_friction", {}).get("Fc"),
            "rig_p_pist_nrmse_before_pct": d.before.errors["p_pist"],
            "rig_p_pist_nrmse_after_pct": d.after.errors["p_pist"]}


def _evaluation(match: str = "", tuning: bool = False) -> dict[str, object]:
    from hil.rigmodel.evalset import EVALUATION, TUNING, rates, run
    from hil.rigmodel.model import load_rig_model

    model = load_rig_model()
    results = []
    prefix = "tune" if tuning else "eval"
    for entry in TUNING if tuning else EVALUATION:
        if match not in entry.name:
            continue
        r = run(entry, model)
        results.append(r)
        print(f"{prefix}: {r['kind']:7s} {r['name']} (seed {r['seed']}): expected "
              f"{r['expected']}, named {r['named']}, alternatives {r['alternatives']}, "
              f"params {r['params']}, unexplained {r['unexplained']}, {r['wall_s']} s",
              file=sys.stderr, flush=True)
    out = {f"{prefix}_{k}": v for k, v in rates(results).items()}
    acquired = [r for r in results if r["acquired"]]
    if acquired:
        out.update({f"{prefix}_acquired_{k}": v for k, v in rates(acquired).items()})
    return out


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
