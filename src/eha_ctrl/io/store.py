"""Receive store: latest value and receive time of every signal; stale values are absent.

Time is passed in (a monotonic clock of the caller, [s]); nothing here reads a clock.

>>> st = RxStore()
>>> st.put({"Press_Pist": 1.0e7}, t_rx=10.000)
>>> st.get("Press_Pist", now=10.002, max_age=0.005)
10000000.0
>>> st.get("Press_Pist", now=10.010, max_age=0.005) is None
True
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from eha_ctrl.errors import ProtocolError

Value = float | int


class RxStore:
    """Latest (value, receive time) per signal name."""

    def __init__(self) -> None:
        self._values: dict[str, tuple[Value, float]] = {}

    def put(self, signals: Mapping[str, Value], t_rx: float) -> None:
        """Store decoded signals received at ``t_rx`` [s, caller's monotonic clock]."""
        if not math.isfinite(t_rx):
            raise ProtocolError(f"store: expected a finite receive time, but got {t_rx!r}")
        values = self._values
        for k, v in signals.items():
            values[k] = (v, t_rx)

    def invalidate(self, names: Iterable[str]) -> None:
        """Make signals absent at once (e.g. a value outside the DBC range)."""
        for k in names:
            self._values.pop(k, None)

    def age(self, name: str, now: float) -> float | None:
        """Time since ``name`` was last received [s], or None if never."""
        item = self._values.get(name)
        return None if item is None else now - item[1]

    def get(self, name: str, now: float, max_age: float) -> Value | None:
        """The value of ``name`` if received within ``max_age`` [s] before ``now`` [s], else None.

        A receive time in the future of ``now`` (clock mix-up) also counts as absent.
        """
        item = self._values.get(name)
        if item is None:
            return None
        age = now - item[1]
        if age < 0.0 or age > max_age:
            return None
        return item[0]

    def fresh(self, names: Iterable[str], now: float, max_age: float) -> dict[str, Value] | None:
        """All of ``names`` if every one is fresh, else None (all or nothing)."""
        out: dict[str, Value] = {}
        for k in names:
            v = self.get(k, now, max_age)
            if v is None:
                return None
            out[k] = v
        return out

    def snapshot(self, now: float, max_age: float) -> dict[str, Value]:
        """Every signal that is fresh at ``now`` (stale ones left out)."""
        return {
            k: v for k, (v, t) in self._values.items() if 0.0 <= now - t <= max_age
        }
