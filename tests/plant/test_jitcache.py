"""The compiled plant's cache directory follows every source it compiles."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

import firmware_model
from firmware_model import jitcache

ROOT = Path(firmware_model.__file__).resolve().parent.parent


def _copy_tree(dst: Path) -> None:
    for pkg in jitcache.PACKAGES:
        (dst / pkg).mkdir(parents=True)
        for f in (ROOT / pkg).glob("*.py"):
            shutil.copy(f, dst / pkg / f.name)


def test_a_change_to_any_compiled_source_moves_the_cache(tmp_path: Path) -> None:
    _copy_tree(tmp_path)
    first = jitcache.cache_dir(tmp_path)
    assert first == jitcache.cache_dir(tmp_path)  # unchanged tree: the same directory
    # an edit of a law the period loop compiles in (not the loop's own file)
    laws = tmp_path / "hil" / "plant" / "laws.py"
    laws.write_text(laws.read_text() + "\n# edited\n")
    second = jitcache.cache_dir(tmp_path)
    assert second != first
    # and of the firmware
    fw = tmp_path / "firmware_model" / "valve_driver.py"
    fw.write_text(fw.read_text() + "\n")
    assert jitcache.cache_dir(tmp_path) not in (first, second)


def test_a_new_cache_directory_removes_the_stale_ones(tmp_path: Path) -> None:
    old = tmp_path / "numba-0000000000000000"
    (old / "plant").mkdir(parents=True)
    (old / "plant" / "advance.nbi").write_bytes(b"stale")
    new = tmp_path / "numba-1111111111111111"
    assert jitcache.prepare(new)
    assert new.is_dir() and not old.exists()


OURS = ("", str(jitcache.cache_dir(ROOT)))  # unset, or set by firmware_model.jitcache


@pytest.mark.skipif(os.environ.get("NUMBA_CACHE_DIR", "") not in OURS,
                    reason="the user set another cache directory")
def test_the_installed_plant_compiles_into_the_directory_of_its_sources() -> None:
    import numba.core.config as config

    from hil.plant.period import advance

    expected = jitcache.cache_dir(ROOT)
    assert config.CACHE_DIR == str(expected)
    assert Path(advance._cache._cache_path).is_relative_to(expected)
