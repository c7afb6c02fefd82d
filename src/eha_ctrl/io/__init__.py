"""The controller's I/O edge: DBC codec, end-to-end protection, receive store, transmit, bus.

Thin by design: it turns frames into named SI values with receive times and back, and
contains no control logic. Modules:

* :mod:`.codec`   strict cantools encode/decode, the one place where bus units become SI;
* :mod:`.e2e`     alive counter + CRC-8 (SAE J1850 over data ID + payload) and the receiver check;
* :mod:`.store`   latest value and receive time per signal, "fresh within max_age or absent";
* :mod:`.rx`      frame → E2E check → decode → store, with drop counters;
* :mod:`.tx`      encode + protect + send, periodic where the backend offers it;
* :mod:`.host`    the host's motion request frame from a :class:`~eha_ctrl.types.Request`;
* :mod:`.bus`     :func:`open_bus` around ``can.Bus`` with clear errors;
* :mod:`.busload` worst-case bus load from the DBC and its cycle times.

One period of a loop, read → (step) → write, on python-can's in-process bus:

>>> import itertools
>>> ctrl, node = open_bus("virtual", "doc"), open_bus("virtual", "doc")
>>> Transmitter(node).send("SENS_Pressures", {"Press_Pist": 120e5, "Press_Rod": 30e5,
...     "Press_A": 121e5, "Press_B": 5e5, "Press_Acc": 4e5})  # doctest: +ELLIPSIS
can.Message(...)
>>> clock = itertools.count(1.0, 0.001).__next__  # stands in for time.monotonic
>>> rx = Receiver()
>>> rx.drain(ctrl, clock)
1
>>> rx.store.get("Press_Pist", now=1.0005, max_age=0.002)  # [Pa], fresh
12000000.0
>>> rx.store.get("Press_Pist", now=1.0100, max_age=0.002) is None  # stale: absent
True
>>> tx = Transmitter(ctrl)
>>> _ = tx.send("CTRL_ValveCmd", {"ValveCmd_DiffPist": 1, "ValveCmd_DiffRod": 0,
...     "ValveCmd_LhPist": 0.8, "ValveCmd_LhRod": 0.0})  # [A]
>>> node.recv(1.0).arbitration_id == 0x110
True
>>> ctrl.shutdown(); node.shutdown()
"""

from eha_ctrl.io.bus import BusError, open_bus
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E, E2EReceiver, Verdict
from eha_ctrl.io.host import HostSender, motion_request_signals
from eha_ctrl.io.rx import Receiver
from eha_ctrl.io.store import RxStore
from eha_ctrl.io.tx import PeriodicFrame, Transmitter

__all__ = [
    "BusError",
    "Codec",
    "E2E",
    "E2EReceiver",
    "HostSender",
    "PeriodicFrame",
    "Receiver",
    "RxStore",
    "Transmitter",
    "Verdict",
    "motion_request_signals",
    "open_bus",
]
