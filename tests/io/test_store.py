"""Receive store: a value is fresh within max_age or absent; nothing reads a clock."""

from __future__ import annotations

import math

import pytest

from eha_ctrl.errors import ProtocolError
from eha_ctrl.io.store import RxStore


@pytest.mark.parametrize(
    "t_rx, now, max_age, present",
    [
        (1.000, 1.000, 0.005, True),
        (1.000, 1.005, 0.005, True),  # exactly max_age old
        (1.000, 1.0051, 0.005, False),
        (1.000, 0.999, 0.005, False),  # received "in the future": clock mix-up
        (1.000, 100.0, math.inf, True),
    ],
)
def test_freshness_table(t_rx, now, max_age, present):
    st = RxStore()
    st.put({"Press_A": 2.0e6}, t_rx)
    assert (st.get("Press_A", now, max_age) is not None) == present


def test_never_received_is_absent_and_has_no_age():
    st = RxStore()
    assert st.get("Press_A", 0.0, 1.0) is None
    assert st.age("Press_A", 0.0) is None


def test_newer_frame_replaces_value_and_time():
    st = RxStore()
    st.put({"Press_A": 1.0}, 1.0)
    st.put({"Press_A": 2.0}, 2.0)
    assert st.get("Press_A", 2.001, 0.01) == 2.0
    assert st.age("Press_A", 2.5) == pytest.approx(0.5)


def test_fresh_is_all_or_nothing_and_snapshot_leaves_stale_out():
    st = RxStore()
    st.put({"a": 1.0}, 1.0)
    st.put({"b": 2.0}, 2.0)
    assert st.fresh(["a", "b"], 2.0, 0.5) is None
    assert st.fresh(["b"], 2.0, 0.5) == {"b": 2.0}
    assert st.snapshot(2.0, 0.5) == {"b": 2.0}


def test_invalidate_and_bad_time():
    st = RxStore()
    st.put({"a": 1.0}, 1.0)
    st.invalidate(["a"])
    assert st.get("a", 1.0, 1.0) is None
    with pytest.raises(ProtocolError):
        st.put({"a": 1.0}, math.nan)
