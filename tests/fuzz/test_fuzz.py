"""Fuzzing (small, fixed seed): bad frames, parameter files and recordings end in a
documented error (eha_ctrl.errors.*) that says where, never in anything else.
``bench/fuzz.py`` runs the same targets at >= 10^5 cases each."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, seed, settings

from hil.faults.fuzz import run_can_recording, run_read_log, targets

TARGETS = targets()  # every log format, BLF included
SMALL = {"decode": 300, "e2e": 300, "daemon_cfg": 200}


def _make(name):
    t = TARGETS[name]

    @seed(20261213)
    @settings(max_examples=SMALL.get(name, 60), deadline=None, derandomize=False,
              database=None, suppress_health_check=list(HealthCheck))
    @given(t.strategy)
    def check(arg):
        t.run(arg)

    return check


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_target(name):
    _make(name)()


def test_a_target_can_fail():
    """A target that lets a non-documented exception through is caught by the harness."""
    from hypothesis import strategies as st

    @seed(1)
    @settings(max_examples=20, deadline=None, database=None)
    @given(st.binary(max_size=4))
    def bad(b):
        if len(b) > 1:
            raise KeyError("escaped")

    with pytest.raises(KeyError):
        bad()


# Found by fuzzing: a short or foreign BLF header made python-can's reader raise struct.error
# or BLFParseError from its constructor, which escaped; read_log now turns that into a
# RecordingError naming the file.


@pytest.mark.parametrize("data", [b"", b"LOGG" + bytes(10), b"not a blf file at all" * 4],
                         ids=["empty", "short-header", "foreign"])
@pytest.mark.parametrize("run", [run_read_log, run_can_recording],
                         ids=["read_log", "load_can_recording"])
def test_bad_blf_header_is_a_recording_error(run, data):
    run((".blf", data))


def test_toml_error_at_end_of_file_names_its_line():
    """Found by bench/fuzz.py: tomllib reports a syntax error at the end of the file as
    '(at end of document)'; the loader names the file's last line instead."""
    from hil.faults.fuzz import run_ctrl_toml

    run_ctrl_toml("period = 0.001\n'")
