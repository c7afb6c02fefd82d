"""Where an output document came from: version, command line, parameter files and their hashes.

Every document the project writes (the suite's summary and report, a diagnosis, the load
cycle and energy tables) records one :func:`provenance` block, so a result can be traced
to the code and the parameters that made it:

>>> import json, tempfile, pathlib
>>> f = pathlib.Path(tempfile.mkdtemp()) / "rig.toml"
>>> _ = f.write_text("[cylinder]\\n")
>>> p = provenance({"rig": f}, ["python", "-m", "hil", "cycle"])
>>> sorted(p)  # doctest: +NORMALIZE_WHITESPACE
['command', 'created', 'git_revision', 'parameter_files', 'python', 'version']
>>> p["parameter_files"]["rig"]["sha256"][:12]
'5f0175e9d625'
>>> p["command"]
'python -m hil cycle'

The version is the installed package's (``importlib.metadata``), or ``pyproject.toml``'s
when the package runs from a source tree that is not installed. ``git_revision`` is the
commit of the source tree if it is a git checkout (``None`` otherwise, never an error).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
import tomllib
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from eha_ctrl.errors import ParamError

DISTRIBUTION = "eha-ctrl"
#: the source tree's root when the package runs from a checkout (src/eha_ctrl/..)
SOURCE_ROOT = Path(__file__).resolve().parents[2]


def project_version() -> str:
    """The project's version: installed metadata, else the source tree's pyproject.toml."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        data = tomllib.loads((SOURCE_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
        return str(data["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "unknown"


def sha256_file(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 16), b""):
                h.update(block)
    except OSError as exc:
        raise ParamError(f"provenance: expected a readable parameter file, but got {path}: "
                         f"{exc.strerror}") from None
    return h.hexdigest()


def git_revision(root: Path = SOURCE_ROOT) -> str | None:
    """The commit of the source tree at ``root`` if it is a git checkout, else None."""
    if not (root / ".git").exists():
        return None
    try:
        res = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5.0, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    rev = res.stdout.strip()
    return rev if res.returncode == 0 and rev else None


def provenance(param_files: Mapping[str, str | os.PathLike[str]],
               argv: Sequence[str] | None = None) -> dict[str, Any]:
    """The provenance block of one output document.

    ``param_files``: name -> parameter file used (rig, controller, suite, model, cycle);
    ``argv``: the command line (default ``sys.argv``). Keys: ``version``, ``command``,
    ``parameter_files`` {name: {path (absolute), sha256}}, ``git_revision`` (or None),
    ``python`` (version and implementation), ``created`` (UTC, ISO 8601, seconds).
    """
    args = list(sys.argv if argv is None else argv)
    files = {name: {"path": str(Path(p).resolve()), "sha256": sha256_file(p)}
             for name, p in param_files.items()}
    return {
        "version": project_version(),
        "command": shlex.join(args),
        "parameter_files": files,
        "git_revision": git_revision(),
        "python": f"{platform.python_implementation()} {platform.python_version()}",
        "created": datetime.now(UTC).replace(microsecond=0).isoformat(),
    }


def markdown(prov: Mapping[str, Any]) -> str:
    """The provenance block as a few Markdown lines for a report's header."""
    lines = [f"Made by eha-ctrl {prov['version']}"
             + (f" (git {str(prov['git_revision'])[:12]})" if prov.get("git_revision") else "")
             + f", {prov['python']}, {prov['created']}: `{prov['command']}`", ""]
    for name, f in prov["parameter_files"].items():
        lines.append(f"- {name}: `{f['path']}` (sha256 `{f['sha256'][:16]}`)")
    return "\n".join(lines) + "\n"
