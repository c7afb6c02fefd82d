"""Fuzz every target at scale: frame decoding, the E2E check, parameter and daemon files,
CAN logs and recordings (the targets of ``hil.faults.fuzz``).

    .venv/bin/python bench/fuzz.py [--cases 100000] [--only decode e2e] [--seed 20261213]

Each target runs ``--cases`` generated inputs (hypothesis, fixed seed, no example
database); an exception other than the project's documented errors is a finding. The
last line is JSON: cases, findings (with the first failing input) and cases/s per target.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402

from hil.faults.fuzz import targets  # noqa: E402


def fuzz_one(name: str, cases: int, rng_seed: int) -> dict[str, object]:
    t = targets()[name]
    findings: dict[str, str] = {}
    done = [0]

    @seed(rng_seed)
    @settings(max_examples=cases, deadline=None, database=None, derandomize=False,
              phases=(Phase.generate,), suppress_health_check=list(HealthCheck))
    @given(t.strategy)
    def run(arg: object) -> None:
        done[0] += 1
        try:
            t.run(arg)
        except Exception as exc:  # a finding: keep the first input per exception type
            key = f"{type(exc).__module__}.{type(exc).__name__}"
            if key not in findings:
                findings[key] = f"{str(exc)[:160]} <- {repr(arg)[:200]}"

    t0 = time.perf_counter()
    run()
    dt = time.perf_counter() - t0
    return {"cases": done[0], "findings": findings, "cases_per_s": round(done[0] / dt, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100_000)
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--seed", type=int, default=20261213)
    args = ap.parse_args(argv)
    names = args.only or sorted(targets())
    out: dict[str, object] = {}
    for n in names:
        r = fuzz_one(n, args.cases, args.seed)
        print(f"{n}: {r['cases']} cases, {len(r['findings'])} finding(s), "  # type: ignore[arg-type]
              f"{r['cases_per_s']} cases/s", file=sys.stderr, flush=True)
        for k, v in r["findings"].items():  # type: ignore[union-attr]
            print(f"  {k}: {v}", file=sys.stderr)
        out[n] = r
    total = sum(len(r["findings"]) for r in out.values())  # type: ignore[arg-type,index]
    print(json.dumps({"targets": out, "findings_total": total}))
    return 0 if total == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
