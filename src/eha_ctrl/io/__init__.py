"""The controller's I/O edge: DBC codec, end-to-end protection, receive store, transmit, bus.

Thin by design: it turns frames into named SI values with receive times and back, and
contains no control logic. Modules:

* :mod:`.codec`   strict cantools encode/decode, the one place where bus units become SI;
* :mod:`.e2e`     alive counter + CRC-8 (SAE J1850 over data ID + payload) and the receiver check;
* :mod:`.store`   latest value and receive time per signal, "fresh within max_age or absent";
* :mod:`.rx`      frame → E2E check → decode → store, with drop counters;
* :mod:`.tx`      encode + protect + send, periodic where the backend offers it;
* :mod:`.bus`     :func:`open_bus` around ``can.Bus`` with clear errors;
* :mod:`.busload` worst-case bus load from the DBC and its cycle times.
"""

from eha_ctrl.io.bus import BusError, open_bus
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E, E2EReceiver, Verdict
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.store import RxStore
from eha_ctrl.io.tx import PeriodicFrame, Transmitter

__all__ = [
    "BusError",
    "Codec",
    "E2E",
    "E2EReceiver",
    "PeriodicFrame",
    "Receiver",
    "RxStore",
    "Transmitter",
    "Verdict",
    "open_bus",
]
