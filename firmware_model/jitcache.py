"""Where the compiled plant and firmware are cached, so that any source change recompiles.

numba keys a function's on-disk cache on its own source file only. The plant's period
loop, for instance, compiles the right-hand side, the component laws and the firmware
into its own machine code; after an edit of ``hil/plant/laws.py`` (the place the
documentation gives for changing physics) the cached loop would silently keep the old
laws. So the compiled packages (:data:`PACKAGES`) share one cache directory named after a
hash of all their sources, ``firmware_model/__pycache__/numba-<hash>``: a change to any of
them starts a fresh directory (and removes the stale ones), an unchanged tree reuses its
cache. :func:`configure` runs when this module is imported (by :mod:`firmware_model`, before
any compiled function is defined; the plant imports it first).

``NUMBA_CACHE_DIR`` set by the user wins; where the package directory is not writable
(a system-wide install) numba's own cache location is left as it is.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path

#: the packages with compiled (``cache=True``) functions that call into each other,
#: relative to the directory holding :mod:`firmware_model`
PACKAGES = ("firmware_model", "hil/plant")
PREFIX = "numba-"


def source_hash(root: Path, packages: tuple[str, ...] = PACKAGES) -> str:
    """A 16-hex-digit hash of the names and contents of the packages' ``*.py`` files."""
    h = hashlib.sha256()
    for pkg in packages:
        for path in sorted((root / pkg).glob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(b"\0")
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


def cache_dir(root: Path, packages: tuple[str, ...] = PACKAGES) -> Path:
    """The cache directory for the sources under ``root`` as they are now."""
    return root / packages[0] / "__pycache__" / (PREFIX + source_hash(root, packages))


def prepare(directory: Path) -> bool:
    """Create ``directory`` and remove its stale siblings; False if it cannot be written."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if not os.access(directory, os.W_OK):
            return False
        for old in directory.parent.glob(PREFIX + "*"):
            if old != directory and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return False
    return True


def configure() -> Path | None:
    """Point numba's cache at :func:`cache_dir` of this installation; returns it (or None
    where the user chose ``NUMBA_CACHE_DIR`` or the directory cannot be written).

    numba reads ``NUMBA_CACHE_DIR`` when it is imported, so where it is not imported yet
    the variable is set (importing numba here would cost a third of a second to every
    process that imports the firmware models without compiling anything); child
    processes inherit it with the same directory. Where numba is already imported its
    configuration is set directly.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    root = Path(__file__).resolve().parent.parent
    try:
        directory = cache_dir(root)
    except OSError:
        return None
    if not prepare(directory):
        return None
    if "numba" in sys.modules:
        from numba.core import config

        config.CACHE_DIR = str(directory)  # type: ignore[attr-defined]  # read from the env
    else:
        os.environ["NUMBA_CACHE_DIR"] = str(directory)
    return directory


#: the directory :func:`configure` chose when this module was imported (None: see there)
CONFIGURED = configure()
