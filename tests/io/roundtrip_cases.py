"""Round-trip cases shared by the virtual-bus tests (host) and the vcan tests (VM).

Every message of the DBC is sent once with values from its own ranges and must arrive in
the receive store with the same (quantised) SI values.
"""

from __future__ import annotations

import can

import can_db
from eha_ctrl.io.codec import Codec, si_unit
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.tx import Transmitter


def message_values(codec: Codec, name: str, k: int = 1) -> dict[str, float]:
    """SI values for every signal of ``name`` except CRC/counter, spread over each range."""
    msg = codec.message(name)
    out = {}
    for i, s in enumerate(msg.signals):
        if s.name.endswith(("_Crc", "_Counter")) and name != "HOST_Sync":
            continue
        frac = ((i * 7 + k * 3) % 11) / 10.0
        v = s.minimum + frac * (s.maximum - s.minimum)
        raw = round((v - s.offset) / s.scale)
        out[s.name] = (raw * s.scale + s.offset) * si_unit(s.unit)[1]
    return out


def round_trip_all(tx_bus: can.BusABC, rx_bus: can.BusABC, timeout: float = 5.0) -> Receiver:
    """Send every DBC message once on ``tx_bus``, receive them on ``rx_bus``; returns the Receiver.

    The receive time handed to the store is a frame counter, not a clock.
    """
    codec = Codec(can_db.load_database())
    tx = Transmitter(tx_bus, codec)
    rx = Receiver(codec)
    sent = {}
    for m in codec.db.messages:
        sent[m.name] = message_values(codec, m.name)
        tx.send(m.name, sent[m.name])
    t = 0.0
    while sum(rx.accepted.values()) < len(sent):
        msg = rx_bus.recv(timeout)
        if msg is None:
            raise AssertionError(f"frames missing: got {dict(rx.accepted)} of {sorted(sent)}")
        t += 1.0
        rx.on_frame(msg, t_rx=t)
    for values in sent.values():
        for k, v in values.items():
            got = rx.store.get(k, now=t, max_age=float("inf"))
            assert got is not None, k
            assert abs(got - v) <= 1e-9 * max(1.0, abs(v)), (k, got, v)
    assert not rx.drops, dict(rx.drops)
    return rx
