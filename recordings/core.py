"""The one recording type every loader returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from eha_ctrl.errors import RecordingError

#: relative jitter of the sample period tolerated before a time base counts as irregular [-]
PERIOD_JITTER = 0.01


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Recording:
    """A table of named channels (1-D float arrays, one value per sample) with units.

    ``time`` names the channel holding the time base [s]; it is strictly increasing.
    ``constants`` holds scalars stored beside the channels (e.g. controller gains), with
    their units in ``constant_units``. ``source`` names the file the data came from.
    Arrays are read-only copies: a recording never changes once built.
    """

    channels: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    time: str
    source: str
    constants: Mapping[str, float] = field(default_factory=dict)
    constant_units: Mapping[str, str] = field(default_factory=dict)
    #: the sample period [s] where it is known better than from this time base: a slice
    #: keeps its recording's (None: the mean period of this time base)
    period: float | None = None

    @staticmethod
    def from_arrays(
        channels: Mapping[str, Any],
        units: Mapping[str, str],
        *,
        source: str,
        time: str = "t",
        constants: Mapping[str, float] | None = None,
        constant_units: Mapping[str, str] | None = None,
        period: float | None = None,
    ) -> Recording:
        """Validate and freeze channels; raise RecordingError naming ``source`` and the field.

        ``period``: the sample period [s] where it is known better than from this time base
        (a slice passes its recording's); None: the mean period of the time base."""
        if time not in channels:
            raise RecordingError(
                f"{source}: expected a time channel '{time}', but got channels {sorted(channels)}"
            )
        arrays: dict[str, np.ndarray] = {}
        n = None
        for name, values in channels.items():
            a = np.asarray(values, dtype=float).ravel()
            if n is None:
                n = a.size
            if a.size != n:
                raise RecordingError(
                    f"{source}: field '{name}': expected {n} samples like the other channels, "
                    f"but got {a.size}"
                )
            if not np.all(np.isfinite(a)):
                bad = int(np.flatnonzero(~np.isfinite(a))[0])
                raise RecordingError(
                    f"{source}: field '{name}': expected finite values, but got {a[bad]} "
                    f"at sample {bad}"
                )
            if name not in units:
                raise RecordingError(f"{source}: field '{name}': expected a unit, but got none")
            arrays[name] = _frozen(a)
        t = arrays[time]
        if t.size < 2:
            raise RecordingError(f"{source}: expected at least 2 samples, but got {t.size}")
        steps = np.diff(t)
        if np.any(steps <= 0):
            bad = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise RecordingError(
                f"{source}: field '{time}': expected strictly increasing time, but got "
                f"{t[bad]} after {t[bad - 1]} at sample {bad}"
            )
        unknown = set(units) - set(arrays)
        if unknown:
            raise RecordingError(
                f"{source}: expected units only for channels, but got units for {sorted(unknown)}"
            )
        consts = dict(constants or {})
        cunits = dict(constant_units or {})
        for k in consts:
            if k not in cunits:
                raise RecordingError(f"{source}: constant '{k}': expected a unit, but got none")
        return Recording(
            MappingProxyType(arrays),
            MappingProxyType(dict(units)),
            time,
            source,
            MappingProxyType({k: float(v) for k, v in consts.items()}),
            MappingProxyType(cunits),
            period,
        )

    @property
    def t(self) -> np.ndarray:
        """Time base [s]."""
        return self.channels[self.time]

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Mean sample period [s] (of the whole recording, for a slice)."""
        if self.period is not None:
            return self.period
        return float(round((self.t[-1] - self.t[0]) / (self.n - 1), 12))

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names other than the time base."""
        return tuple(k for k in self.channels if k != self.time)

    def is_regular(self) -> bool:
        """True if every sample period is within PERIOD_JITTER of the mean."""
        return bool(np.all(np.abs(np.diff(self.t) - self.dt) <= PERIOD_JITTER * self.dt))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.channels[name]
        except KeyError:
            raise RecordingError(
                f"{self.source}: expected a channel '{name}', but got {sorted(self.channels)}"
            ) from None

    def unit(self, name: str) -> str:
        """The unit of a channel."""
        self[name]
        return self.units[name]

    def require(self, spec: Mapping[str, str]) -> None:
        """Check that each named channel exists with the given unit."""
        for name, unit in spec.items():
            got = self.unit(name)
            if got != unit:
                raise RecordingError(
                    f"{self.source}: channel '{name}': expected unit [{unit}], but got [{got}]"
                )

    def with_channels(self, extra: Mapping[str, np.ndarray], units: Mapping[str, str]) -> Recording:
        """A copy with channels added or replaced."""
        ch = dict(self.channels)
        ch.update(extra)
        un = dict(self.units)
        un.update(units)
        return Recording.from_arrays(
            ch, un, source=self.source, time=self.time,
            constants=self.constants, constant_units=self.constant_units, period=self.period,
        )

    def slice(self, start: int, stop: int) -> Recording:
        """Samples ``start:stop`` as a new recording, with this recording's sample period
        (a replay of a slice then steps exactly as one of the whole)."""
        return Recording.from_arrays(
            {k: v[start:stop] for k, v in self.channels.items()}, self.units,
            source=f"{self.source}[{start}:{stop}]", time=self.time,
            constants=self.constants, constant_units=self.constant_units, period=self.dt,
        )

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        return (_rebuild, (dict(self.channels), dict(self.units), self.time, self.source,
                           dict(self.constants), dict(self.constant_units), self.period))


def _rebuild(channels: dict[str, np.ndarray], units: dict[str, str], time: str, source: str,
             constants: dict[str, float], constant_units: dict[str, str],
             period: float | None = None) -> Recording:
    return Recording.from_arrays(channels, units, source=source, time=time,
                                 constants=constants, constant_units=constant_units,
                                 period=period)
