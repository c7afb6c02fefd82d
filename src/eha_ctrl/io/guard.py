"""Source guard: E2E decisions per control period against a second sender on the bus.

The 4-bit alive counter and the CRC of a protected message tell a corrupted or stale frame
from a good one, not a second node from the genuine one: a foreign frame whose counter
happens to be the next one passes (1 time in 16 for a replayed log, every time for a log
replayed in phase). :class:`SourceGuard` decides once per period: a message that arrived
more than once with a well-formed frame in one period has two sources, so none of its
frames of that period is used; E2E anomalies (bad CRC, repeat, jump, two sources) within a
sliding window trip the guard until the window has been clean for ``clear_periods``.

:class:`RequestGuard` is the controller's side of it (see :class:`~eha_ctrl.io.rx.Receiver`):
the host's motion request is held back until the period ends and used only if it was the
period's single valid frame; a frame with an ID the controller itself transmits arriving
from the bus is another node impersonating the controller. While tripped the request is
*absent*, which the supervisor answers with HOLD; leaving HOLD then needs the host's reset.

>>> g = SourceGuard(("HOST_MotionReq",))
>>> for _ in range(3):
...     g.saw("HOST_MotionReq", Verdict.OK); g.saw("HOST_MotionReq", Verdict.OK)
...     _ = g.end_period()
>>> g.tripped, g.rejected["sources"]
(True, 6)
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass

import can

from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import Verdict

log = logging.getLogger("eha_ctrl.io.guard")

#: the request the controller acts on, and the IDs only the controller transmits
MOTION_REQ = "HOST_MotionReq"
OWN_IDS = ("CTRL_InverterCmd", "CTRL_ValveCmd", "CTRL_Status")
#: frames remembered per own ID to recognise their echo (1 s of a 1 kHz stream)
ECHO_MEMORY = 1000


@dataclass(frozen=True)
class GuardParams:
    """Thresholds of :class:`SourceGuard`."""

    window: int = 20  # [periods] sliding window of E2E anomalies
    trip_anomalies: int = 3  # [-] anomalies within the window that trip
    clear_periods: int = 100  # [periods] clean periods before a trip clears
    #: real time: frames of one sender may bunch (a late frame, then the next on time), so
    #: several frames in one period whose E2E verdicts are all OK (counters in sequence)
    #: are one source, the last one is used. A foreign frame that slips in with the next
    #: counter makes the genuine one a repeat, an anomaly, one period later.
    allow_bunching: bool = False


class SourceGuard:
    """Per-period E2E decisions for a set of protected messages (see module doc).

    Feed every received frame's verdict with :meth:`saw`; call :meth:`end_period` once per
    period: it returns the messages whose single frame of the period may be used.
    Holds no clock: a period is whatever the caller says it is.
    """

    def __init__(self, names: Iterable[str], params: GuardParams | None = None) -> None:
        self.names = tuple(names)
        self.p = params if params is not None else GuardParams()
        self.rejected: Counter[str] = Counter()  # reasons: crc, repeat, jump, length, sources
        self.accepted: Counter[str] = Counter()
        self.trips = 0
        self.tripped = False
        self.log: list[str] = []
        self._seen: Counter[str] = Counter()
        self._ok: Counter[str] = Counter()
        self._anom: deque[int] = deque()
        self._period = 0
        self._clean = 0

    def saw(self, name: str, verdict: Verdict) -> None:
        """One received frame of ``name`` with its E2E verdict."""
        if verdict == Verdict.CRC or verdict == Verdict.LENGTH:
            self.rejected[verdict.value] += 1
            self._anomaly()
            return
        self._seen[name] += 1  # well-formed: it came from a node that knows the data ID
        if verdict == Verdict.OK:
            self._ok[name] += 1
        else:
            self.rejected[verdict.value] += 1
            self._anomaly()

    def _anomaly(self) -> None:
        self._anom.append(self._period)

    def end_period(self) -> set[str]:
        """Close the period: the messages whose frame may be used (at most one each)."""
        use = set()
        for n in self.names:
            k = self._seen[n]
            bunched = k > 1 and self.p.allow_bunching and self._ok[n] == k
            if k > 1 and not bunched:  # two senders of one ID in one period
                self.rejected["sources"] += k
                self._anomaly()
            elif k >= 1 and self._ok[n] and not self.tripped:
                use.add(n)
                self.accepted[n] += 1
        self._seen.clear()
        self._ok.clear()
        while self._anom and self._anom[0] <= self._period - self.p.window:
            self._anom.popleft()
        n_anom = len(self._anom)
        if not self.tripped and n_anom >= self.p.trip_anomalies:
            self.tripped = True
            self.trips += 1
            self._clean = 0
            self.log.append(f"period {self._period}: E2E attack: {n_anom} anomalies in "
                            f"{self.p.window} periods ({dict(self.rejected)}): tripped")
        elif self.tripped:
            self._clean = 0 if n_anom else self._clean + 1
            if self._clean >= self.p.clear_periods:
                self.tripped = False
                self.log.append(f"period {self._period}: {self.p.clear_periods} clean periods: "
                                "trip cleared")
        self._period += 1
        return use


class RequestGuard:
    """The controller's source guard (module doc), used by :class:`~eha_ctrl.io.rx.Receiver`.

    ``held`` is the period's request frame (with its receive time) waiting for the end of
    the period; ``audit``, if a list, receives every frame whose values were used.
    """

    def __init__(self, codec: Codec, params: GuardParams | None = None, *,
                 names: Iterable[str] = (MOTION_REQ,), own: Iterable[str] = OWN_IDS,
                 audit: list[can.Message] | None = None) -> None:
        self.audit = audit
        self.guard = SourceGuard(names, params)
        self.ids = {codec.message(n).frame_id: n for n in self.guard.names}
        self.own = {codec.message(n).frame_id for n in own}
        self.signals = {n: [s.name for s in codec.message(n).signals] for n in self.guard.names}
        self.held: dict[str, tuple[can.Message, float]] = {}
        # the last ECHO_MEMORY frames sent per own ID (an echo can come late under load)
        self._sent: dict[int, deque[bytes]] = {fid: deque() for fid in self.own}
        self._sent_n: Counter[bytes] = Counter()
        self.impersonations = 0
        self._was_tripped = False

    @property
    def tripped(self) -> bool:
        return self.guard.tripped

    def note_sent(self, msg: can.Message) -> None:
        """A frame this node sent (some buses, e.g. udp_multicast, echo it back)."""
        q = self._sent.get(msg.arbitration_id)
        if q is None:
            return
        key = bytes(msg.data) + msg.arbitration_id.to_bytes(4, "little")
        q.append(key)
        self._sent_n[key] += 1
        if len(q) > ECHO_MEMORY:
            old = q.popleft()
            self._sent_n[old] -= 1
            if not self._sent_n[old]:
                del self._sent_n[old]

    def is_echo(self, msg: can.Message) -> bool:
        """``msg`` is one of the last frames this node sent with that ID."""
        return (bytes(msg.data) + msg.arbitration_id.to_bytes(4, "little")) in self._sent_n

    def impersonation(self) -> None:
        """A frame with one of the controller's own IDs came from the bus."""
        self.impersonations += 1
        self.guard.rejected["impersonation"] += 1
        self.guard._anomaly()

    def saw(self, name: str, msg: can.Message, t_rx: float, verdict: Verdict) -> None:
        """A frame of a guarded message with its E2E verdict; a valid one is held."""
        self.guard.saw(name, verdict)
        if verdict == Verdict.OK:
            self.held[name] = (msg, t_rx)

    def end_period(self) -> tuple[dict[str, tuple[can.Message, float]], list[str]]:
        """Close the period: (frames to use by name, signals to make absent)."""
        use = self.guard.end_period()
        frames = {n: self.held[n] for n in use if n in self.held}
        self.held.clear()
        if self.audit is not None:
            self.audit.extend(m for m, _ in frames.values())
        absent: list[str] = []
        if self.guard.tripped:
            for sigs in self.signals.values():
                absent.extend(sigs)
        if self.guard.tripped != self._was_tripped:
            log.warning("%s", self.guard.log[-1] if self.guard.log else "source guard changed")
            self._was_tripped = self.guard.tripped
        return frames, absent
