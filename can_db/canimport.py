"""python-can without its MF4 import at start-up.

``import can`` imports python-can's MF4 reader and writer, and they import asammdf, and with
it pandas and canmatrix, whenever asammdf is installed: about 500 modules, half of what a
daemon or rig process loads, and 0.6 s of its start on a desktop PC (minutes in an emulated
test machine). Only a process that reads or writes an ``.mf4`` CAN log needs them.

Every package of the project imports this module first: ``can_db`` before cantools (which
imports python-can), the others at the top of their ``__init__``. It imports ``can`` with
asammdf held back, so python-can's MF4 module loads as if asammdf were not installed;
:func:`mf4_ready` re-runs that module once asammdf is wanted. Code that hands an ``.mf4``
path to ``can.Logger`` / ``can.LogReader`` or uses ``can.MF4Writer`` / ``can.MF4Reader``
calls it first. Importing asammdf directly (``from asammdf import MDF``) works at any time
and needs no call.

When ``can`` was imported before this module (by a user's script, say), nothing is held
back and :func:`mf4_ready` has nothing to do.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys


def _import_can() -> None:
    if "can" in sys.modules:
        return
    hold = "asammdf" not in sys.modules
    if hold:
        sys.modules["asammdf"] = None  # type: ignore[assignment]  # "import asammdf" fails
    try:
        import can  # noqa: F401
    finally:
        if hold and sys.modules.get("asammdf", ...) is None:
            del sys.modules["asammdf"]


_import_can()


def mf4_ready() -> bool:
    """Let python-can read and write ``.mf4`` logs: True if it can (asammdf is installed).

    Re-runs ``can.io.mf4`` with asammdf importable (once) and points the names python-can
    hands out (``can.MF4Writer``, ``can.MF4Reader``, the suffix tables of ``can.Logger`` and
    ``can.LogReader``) at its classes. When asammdf is missing this returns False and
    python-can's own error ("asammdf is not installed") stays what a caller sees.
    """
    import can
    import can.io.logger
    import can.io.mf4
    import can.io.player

    mf4 = can.io.mf4
    if mf4.asammdf is not None:
        return True
    if importlib.util.find_spec("asammdf") is None:
        return False
    importlib.reload(mf4)
    for space in (can, can.io):
        space.MF4Writer, space.MF4Reader = mf4.MF4Writer, mf4.MF4Reader
    can.io.logger.MESSAGE_WRITERS[".mf4"] = mf4.MF4Writer
    can.io.player.MESSAGE_READERS[".mf4"] = mf4.MF4Reader
    return True
