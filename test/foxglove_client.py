"""A client of the Foxglove WebSocket protocol, written from its description
(github.com/foxglove/ws-protocol, docs/spec.md, subprotocol ``foxglove.sdk.v1`` of foxglove-sdk):
JSON text frames for control (``serverInfo``, ``advertise``, ``advertiseServices``, ``subscribe``,
``getParameters``, ``setParameters``, ``parameterValues``, ``status``, ``serviceCallFailure``),
little-endian binary frames for data (server: opcode 1 message data ``u32 subscription id, u64 log
time, payload``, opcode 3 service call response ``u32 service id, u32 call id, u32 encoding length,
encoding, payload``; client: opcode 2 service call request, the same layout).

A reader thread takes every frame in; :meth:`FoxgloveClient.stall` stops it, so the server sees a
client that reads nothing (the TCP window closes once the socket buffers are full).
"""

from __future__ import annotations

import json
import struct
import threading
import time
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveClient:
    def __init__(self, url: str, read: bool = True) -> None:
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], proxy=None, max_queue=4 if not read else 4096,
                          open_timeout=10).__enter__()
        self.channels: dict[int, dict] = {}
        self.services: dict[str, dict] = {}
        self.statuses: list[dict] = []
        self.replies: dict[str, Any] = {}
        self.messages: dict[int, list[tuple[int, bytes]]] = {}
        """Channel id -> (log time ns, payload) in arrival order."""
        self._subs: dict[int, int] = {}
        self._next_sub = 1
        self._call = 1
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            except ConnectionClosed:
                return
            with self._cond:
                if isinstance(frame, str):
                    self._text(json.loads(frame))
                else:
                    self._binary(frame)
                self._cond.notify_all()

    def _text(self, m: dict) -> None:
        op = m.get("op")
        if op == "advertise":
            for c in m["channels"]:
                self.channels[c["id"]] = c
        elif op == "advertiseServices":
            for s in m["services"]:
                self.services[s["name"]] = s
        elif op == "status":
            self.statuses.append(m)
        elif op == "parameterValues" and "id" in m:
            self.replies[m["id"]] = m["parameters"]
        elif op == "serviceCallFailure":
            self.replies[f"call {m['callId']}"] = RuntimeError(m["message"])

    def _binary(self, b: bytes) -> None:
        if b[0] == 1:
            sub, log_time = struct.unpack_from("<IQ", b, 1)
            channel = self._subs.get(sub)
            if channel is not None:
                self.messages.setdefault(channel, []).append((log_time, b[13:]))
        elif b[0] == 3:
            _, call, n = struct.unpack_from("<III", b, 1)
            self.replies[f"call {call}"] = b[13 + n:]

    def wait(self, what, timeout: float = 30.0) -> Any:
        """``what()`` once it is true (checked on every frame), else TimeoutError."""
        end = time.monotonic() + timeout
        with self._cond:
            while not (got := what()):
                left = end - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no answer within {timeout} s")
                self._cond.wait(left)
            return got

    def channel(self, topic: str) -> dict:
        return self.wait(lambda: next((c for c in self.channels.values() if c["topic"] == topic), None))

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        for topic in topics:
            c = self.channel(topic)
            self._subs[self._next_sub] = c["id"]
            subs.append({"id": self._next_sub, "channelId": c["id"]})
            self._next_sub += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def received(self, topic: str) -> list[tuple[int, bytes]]:
        with self._cond:
            return list(self.messages.get(self.channel(topic)["id"], []))

    def get_parameters(self, names: list[str], request: str) -> list[dict]:
        self.ws.send(json.dumps({"op": "getParameters", "parameterNames": names, "id": request}))
        self.wait(lambda: request in self.replies)
        return self.replies[request]

    def set_parameters(self, params: list[dict], request: str) -> list[dict]:
        self.ws.send(json.dumps({"op": "setParameters", "parameters": params, "id": request}))
        self.wait(lambda: request in self.replies)
        return self.replies[request]

    def call_service(self, name: str, payload: bytes, encoding: str = "json") -> bytes:
        service = self.wait(lambda: self.services.get(name))
        call, self._call = self._call, self._call + 1
        enc = encoding.encode()
        self.ws.send(struct.pack("<BIII", 2, service["id"], call, len(enc)) + enc + payload)
        self.wait(lambda: f"call {call}" in self.replies)
        got = self.replies[f"call {call}"]
        if isinstance(got, Exception):
            raise got
        return got

    def stall(self) -> None:
        """Read nothing more."""
        self._stop.set()
        self._thread.join()

    def close(self) -> None:
        self._stop.set()
        self.ws.close()
        self._thread.join()


def connect_when_up(url: str, timeout: float = 60.0, read: bool = True) -> FoxgloveClient:
    """A client of ``url`` once its server listens (polled), else the last connection error."""
    end = time.monotonic() + timeout
    while True:
        try:
            return FoxgloveClient(url, read)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)
