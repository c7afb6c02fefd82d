"""Benchmark: a full diagnosis of the EMPS recording; JSON with wall times on the last line.

    python bench/diagnose.py [PATH_TO_DATA_EMPS.mat]

Prints progress and findings on stderr and, as its last stdout line, a JSON object with
``emps_wall_s`` (calibrated nominal model, all candidate effects, 2 workers) and the
figures found. ``rig_wall_s`` is omitted until the rig model adapter is available.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hil.diagnose.diagnosis import diagnose  # noqa: E402
from hil.diagnose.emps import load_model  # noqa: E402
from hil.recordings import from_emps_mat  # noqa: E402

DEFAULT = Path("/work/shared/data/emps/DATA_EMPS.mat")


def main(argv: list[str]) -> int:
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
    print("rig_wall_s omitted: the rig model adapter (hil.diagnose.rig) is not available yet",
          file=sys.stderr)
    out = {
        "emps_wall_s": round(wall, 2),
        "emps_effects": sorted(found),
        "emps_Fc_N": found.get("coulomb_friction", {}).get("Fc"),
        "emps_offset_N": found.get("force_offset", {}).get("F0"),
        "emps_qm_nrmse_before_pct": d.before.errors["qm"],
        "emps_qm_nrmse_after_pct": d.after.errors["qm"],
        "emps_vir_nrmse_before_pct": d.before.errors["vir"],
        "emps_vir_nrmse_after_pct": d.after.errors["vir"],
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
