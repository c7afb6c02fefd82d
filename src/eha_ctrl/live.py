"""Live view: the loop's internal signals streamed to Foxglove, off the real-time path.

:class:`LiveStream` is the consumer of a :class:`~eha_ctrl.observe.LiveQueue`: a thread
of its own takes the observations the loop queued, makes each a flat JSON sample
(:func:`eha_ctrl.observe.sample_of`) and logs it on the channel :data:`TOPIC` to a
Foxglove WebSocket server (``foxglove.start_server``; open ``ws://HOST:PORT`` in the
Foxglove app) and/or an MCAP file of the same stream (``foxglove.open_mcap``). The loop
never waits on it: a slow or stalled consumer only makes the queue drop observations.

foxglove-sdk is the optional extra ``live`` (``pip install 'eha-ctrl[live]'``); only this
module imports it, and only in :func:`require_foxglove`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from eha_ctrl.errors import EhaError
from eha_ctrl.observe import LiveQueue, Observation, json_schema, sample_of

__all__ = ["DEFAULT_PORT", "TOPIC", "LiveStream", "SampleFn", "controller_sample",
           "require_foxglove"]

TOPIC = "/eha/ctrl"
DEFAULT_PORT = 8765

#: (queued item, drops so far) -> (time [s], JSON sample)
SampleFn = Callable[[Any, int], tuple[float, dict[str, Any]]]


def controller_sample(obs: Observation, drops: int) -> tuple[float, dict[str, Any]]:
    """The controller's sample of one observation (:func:`eha_ctrl.observe.sample_of`)."""
    return obs.t, sample_of(obs, drops)


def require_foxglove() -> ModuleType:
    """The ``foxglove`` module, or :class:`EhaError` naming the extra to install."""
    try:
        import foxglove
    except ImportError:
        raise EhaError("--live: expected foxglove-sdk (the extra 'live': pip install "
                       "'eha-ctrl[live]'), but got no module 'foxglove'") from None
    return foxglove


class LiveStream:
    """Consumer thread: observations of ``queue`` -> Foxglove server and/or MCAP file."""

    def __init__(self, queue: LiveQueue, *, port: int | None = DEFAULT_PORT,
                 host: str = "127.0.0.1", mcap: str | Path | None = None,
                 name: str = "eha-ctrl", epoch_ns: int | None = None, topic: str = TOPIC,
                 schema: dict[str, Any] | None = None,
                 sample: SampleFn = controller_sample) -> None:
        """``port``: the WebSocket server's TCP port (0: any free one, None: no server);
        ``mcap``: write the stream to this file as well (replaced if it exists);
        ``epoch_ns``: the log time [ns] of loop time 0 (default: now); ``topic``,
        ``schema`` (JSON schema) and ``sample`` (item -> sample): the channel and what it
        carries, by default the controller's (:mod:`eha_ctrl.observe`)."""
        if port is None and mcap is None:
            raise EhaError("live view: expected a server port or an MCAP file, but got "
                           "neither")
        self.queue = queue
        self.port = port
        self.host = host
        self.mcap_path = None if mcap is None else Path(mcap)
        self.name = name
        self.epoch_ns = time.time_ns() if epoch_ns is None else epoch_ns
        self.sent = 0
        self.topic = topic
        self.schema = schema if schema is not None else json_schema()
        self.sample = sample
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._server: Any = None
        self._writer: Any = None
        self._channel: Any = None
        self._context: Any = None

    def start(self) -> LiveStream:
        """Open the sinks and start the consumer thread."""
        fg = require_foxglove()
        ctx = self._context = fg.Context()  # kept: its channels close with it
        if self.mcap_path is not None:
            self._writer = fg.open_mcap(str(self.mcap_path), allow_overwrite=True,
                                        context=ctx)
        if self.port is not None:
            try:
                self._server = fg.start_server(name=self.name, host=self.host,
                                               port=self.port, context=ctx)
            except Exception as exc:
                self._close_sinks()
                raise EhaError(f"--live-port: expected a free TCP port on {self.host}, but "
                               f"got {self.port} ({exc})") from None
            self.port = int(self._server.port)
        self._channel = fg.Channel(self.topic, schema=self.schema, context=ctx)
        self._thread = threading.Thread(target=self._run, name="eha-live", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while True:
            item = self.queue.get(timeout=0.05)
            if item is None:
                if self._stop.is_set():
                    return
                continue
            t, sample = self.sample(item, self.queue.drops)
            self.publish(sample, t)

    def publish(self, sample: dict[str, Any], t: float) -> None:
        """Log one sample at loop time ``t`` [s]."""
        self._channel.log(sample, log_time=self.epoch_ns + int(round(t * 1e9)))
        self.sent += 1

    def stop(self) -> None:
        """Publish what is still queued, stop the thread, close the file and the server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._close_sinks()

    def _close_sinks(self) -> None:
        if self._channel is not None:
            self._channel.close()
            self._channel = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._server is not None:
            self._server.stop()
            self._server = None
        self._context = None

    def has_sinks(self) -> bool:
        """Whether anything takes the stream now (an MCAP file, a subscribed client)."""
        return self._channel is not None and bool(self._channel.has_sinks())

    @property
    def url(self) -> str:
        """The WebSocket address to open in Foxglove ('' without a server)."""
        return f"ws://{self.host}:{self.port}" if self._server is not None else ""
