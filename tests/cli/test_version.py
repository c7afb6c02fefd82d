"""``--version`` of both commands and the provenance block every output records."""

from __future__ import annotations

import hashlib
import importlib.metadata
import subprocess
import sys
from pathlib import Path

import pytest

from eha_ctrl import provenance as prov_mod
from eha_ctrl.provenance import git_revision, project_version, provenance

ROOT = Path(__file__).resolve().parents[2]


def test_version_is_the_installed_metadata() -> None:
    assert project_version() == importlib.metadata.version("eha-ctrl")


def test_version_falls_back_to_pyproject(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(prov_mod.importlib.metadata, "version", missing)
    import tomllib

    expected = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert project_version() == expected


@pytest.mark.parametrize("cmd", [[str(Path(sys.executable).parent / "eha-ctrl")],
                                 [sys.executable, "-m", "hil"]])
def test_version_option_prints_the_version(cmd: list[str]) -> None:
    res = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=60,
                         check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith(f" {project_version()}")


def test_provenance_hashes_the_files(tmp_path: Path) -> None:
    f = tmp_path / "rig.toml"
    f.write_bytes(b"[cylinder]\nbore = 0.05\n")
    p = provenance({"rig": f}, ["python", "-m", "hil", "cycle", "--rig", str(f)])
    assert p["parameter_files"] == {"rig": {"path": str(f.resolve()),
                                            "sha256": hashlib.sha256(f.read_bytes()).hexdigest()}}
    assert p["command"] == f"python -m hil cycle --rig {f}"
    assert p["created"].endswith("+00:00") and p["python"]
    assert p["git_revision"] == git_revision()


def test_no_git_checkout_is_no_error(tmp_path: Path) -> None:
    assert git_revision(tmp_path) is None


def test_missing_file_names_it(tmp_path: Path) -> None:
    from eha_ctrl.errors import ParamError

    with pytest.raises(ParamError, match="expected a readable parameter file"):
        provenance({"rig": tmp_path / "nope.toml"}, [])
