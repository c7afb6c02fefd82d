"""A minimal Foxglove WebSocket client for the tests: handshake, advertise, subscribe,
message data (the SDK's protocol ``foxglove.sdk.v1``), on a plain socket."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
from typing import Any


class WsClient:
    """Connects to ``ws://host:port`` and reads the server's frames."""

    def __init__(self, host: str, port: int, timeout: float = 10.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           "Sec-WebSocket-Version: 13\r\n"
                           "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if not head.startswith(b"HTTP/1.1 101"):
            raise ConnectionError(f"expected HTTP 101, but got {head[:40]!r}")
        self.channels: dict[str, int] = {}  # topic -> channel ID

    def _exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("expected more data, but the server closed")
            buf += chunk
        return buf

    def frame(self) -> tuple[int, bytes]:
        """(opcode, payload) of the next frame (unfragmented, unmasked from a server)."""
        b0, b1 = self._exact(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._exact(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._exact(8))[0]
        return b0 & 0x0F, self._exact(n)

    def send_json(self, obj: Any) -> None:
        data = json.dumps(obj).encode()
        mask = os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126
                                else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def subscribe(self, topic: str, sub_id: int = 1) -> None:
        """Read text frames until ``topic`` is advertised, then subscribe to it."""
        while topic not in self.channels:
            op, data = self.frame()
            if op == 1:
                msg = json.loads(data)
                if msg.get("op") == "advertise":
                    self.channels.update({c["topic"]: c["id"] for c in msg["channels"]})
        self.send_json({"op": "subscribe",
                        "subscriptions": [{"id": sub_id, "channelId": self.channels[topic]}]})

    def message(self) -> tuple[int, dict[str, Any]]:
        """(log time [ns], JSON payload) of the next message data frame."""
        while True:
            op, data = self.frame()
            if op == 2 and data[0] == 1:  # binary, message data
                _, t_ns = struct.unpack_from("<IQ", data, 1)
                return t_ns, json.loads(data[13:])

    def close(self) -> None:
        self.sock.close()
