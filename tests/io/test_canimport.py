"""python-can without its MF4 start-up import (:mod:`can_db.canimport`).

Each check runs in a fresh interpreter: in this one ``can`` and asammdf are long imported.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _python(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.strip()


def test_the_daemon_and_the_rig_start_without_asammdf_and_pandas() -> None:
    out = _python("import sys, eha_ctrl.cli, hil.cli, recordings, diagnosis\n"
                  "print(sorted(m for m in ('asammdf', 'pandas', 'canmatrix')"
                  " if m in sys.modules))")
    assert out == "[]"


def test_an_mf4_log_is_written_and_read_after_mf4_ready(tmp_path: Path) -> None:
    path = tmp_path / "bus.mf4"
    out = _python(f"""
import eha_ctrl
import can
from can_db.canimport import mf4_ready
try:
    can.Logger({str(path)!r})
except NotImplementedError:
    print("held back")
assert mf4_ready() and mf4_ready()
with can.Logger({str(path)!r}) as w:
    for i in range(5):
        w.on_message_received(can.Message(timestamp=1.0 + i, arbitration_id=0x100 + i,
                                          data=bytes([i] * 8)))
print([m.arbitration_id for m in can.LogReader({str(path)!r})])
""")
    assert out.splitlines() == ["held back", str(list(range(0x100, 0x105)))]


def test_a_direct_asammdf_import_needs_no_call() -> None:
    assert _python("import eha_ctrl, can\nfrom asammdf import MDF\nprint(MDF.__name__)") == "MDF"


def test_nothing_is_held_back_when_can_came_first() -> None:
    out = _python("import can, sys, eha_ctrl\nfrom can_db.canimport import mf4_ready\n"
                  "print('asammdf' in sys.modules, mf4_ready())")
    assert out == "True True"
