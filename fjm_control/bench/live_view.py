"""``fjm bench`` part (m): the loop with the live view on, beside the same run without it.

The bench's scheme in separate processes with a recorder, run after run in turn: without the live
view, and with ``fjm_live`` served to one client (a process of its own) that subscribes to
every channel and reads every frame, as the Foxglove app does. The client speaks the Foxglove
WebSocket protocol over the standard library alone (RFC 6455 framing; subprotocol
``foxglove.sdk.v1``): a JSON ``subscribe`` for each advertised channel, then counting the binary
message-data frames (opcode 1: subscription id, log time, payload) per channel.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import statistics
import signal
import struct
import subprocess
import sys
import threading
import time
from typing import Callable

from fjm_control.bench.drivers import median_range

CASES = {"without": {}, "with": {"live": True}}
"""The cases of the part, by name: whether the run serves the live view."""
LIVE_S = 20.0
"""s of response after the step in each run."""
SUBPROTOCOL = "foxglove.sdk.v1"
CLIENT_NICENESS = 10
"""The client's process runs this much nicer, as ``fjm_live`` does: an app beside the loop on a
small machine takes what the loop leaves (docs/live.md)."""


class Watcher:
    """A client of ``ws://127.0.0.1:<port>`` that subscribes to every channel and counts the
    messages of each until :meth:`stop` (:func:`watch` runs it in a process of its own)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.counts: dict[str, int] = {}
        self.first_at: float | None = None
        self.last_at: float | None = None
        self.error: str | None = None
        self._buf = bytearray()
        self._fragments: list[bytes] = []
        self._opcode = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _connect(self) -> socket.socket | None:
        while not self._stop.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
            except OSError:
                time.sleep(0.05)
                continue
            s.settimeout(10.0)
            key = base64.b64encode(os.urandom(16)).decode()
            s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\nUpgrade: websocket\r\n"
                       f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                       f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
            while b"\r\n\r\n" not in self._buf:
                chunk = s.recv(4096)
                if not chunk:
                    raise ConnectionError("the server closed the connection during the handshake")
                self._buf += chunk
            end = self._buf.index(b"\r\n\r\n") + 4
            head = bytes(self._buf[:end])
            del self._buf[:end]
            if not head.startswith(b"HTTP/1.1 101"):
                raise ConnectionError(f"handshake refused: {head.splitlines()[0]!r}")
            return s
        return None

    def _frame(self) -> tuple[int, bytes] | None:
        """The next whole message in the buffer (fragments joined), or None until more comes."""
        while True:
            buf = self._buf
            if len(buf) < 2:
                return None
            fin, opcode, masked, n = buf[0] & 0x80, buf[0] & 0x0F, buf[1] & 0x80, buf[1] & 0x7F
            at = 2
            if n == 126:
                if len(buf) < 4:
                    return None
                (n,) = struct.unpack_from(">H", buf, 2)
                at = 4
            elif n == 127:
                if len(buf) < 10:
                    return None
                (n,) = struct.unpack_from(">Q", buf, 2)
                at = 10
            if masked:
                raise ConnectionError("a server frame is masked (RFC 6455 5.1)")
            if len(buf) < at + n:
                return None
            payload = bytes(buf[at:at + n])
            del buf[:at + n]
            if opcode >= 8:
                return opcode, payload
            if opcode != 0:
                self._opcode = opcode
            self._fragments.append(payload)
            if fin:
                data, self._fragments = b"".join(self._fragments), []
                return self._opcode, data

    @staticmethod
    def _send(s: socket.socket, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode]) + (bytes([0x80 | n]) if n < 126 else
                                         struct.pack(">BH", 0x80 | 126, n) if n < 65536 else
                                         struct.pack(">BQ", 0x80 | 127, n))
        s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def _run(self) -> None:
        try:
            s = self._connect()
            if s is not None:
                with s:
                    self._serve(s)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"

    def _serve(self, s: socket.socket) -> None:
        topics: dict[int, str] = {}
        next_id = 1
        s.settimeout(0.2)
        while not self._stop.is_set():
            got = self._frame()
            if got is None:
                try:
                    chunk = s.recv(65536)
                except socket.timeout:
                    continue
                if not chunk:
                    return
                self._buf += chunk
                continue
            opcode, data = got
            if opcode == 1:
                msg = json.loads(data)
                if msg.get("op") == "advertise":
                    subs = []
                    for c in msg["channels"]:
                        topics[next_id] = c["topic"]
                        subs.append({"id": next_id, "channelId": c["id"]})
                        next_id += 1
                    self._send(s, 1, json.dumps({"op": "subscribe", "subscriptions": subs}).encode())
            elif opcode == 2 and data[:1] == b"\x01":
                (sub,) = struct.unpack_from("<I", data, 1)
                topic = topics.get(sub, "?")
                self.counts[topic] = self.counts.get(topic, 0) + 1
                now = time.monotonic()
                self.first_at = self.first_at if self.first_at is not None else now
                self.last_at = now
            elif opcode == 9:
                self._send(s, 10, data)
            elif opcode == 8:
                return

    def stop(self) -> dict:
        """Stop reading; what was received: messages per channel, the span (s) they came over, and
        the error that ended the client early, if one did."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        span = (self.last_at - self.first_at) if self.first_at is not None else 0.0
        return {"messages": dict(sorted(self.counts.items())), "span_s": span, "error": self.error}


def watch(port: int) -> int:
    """``python -m fjm_control.bench.live_view PORT``: a :class:`Watcher` in a process of its own
    (so that its reading takes nothing from the process that runs the graph), :data:`CLIENT_NICENESS`
    nicer, until SIGTERM or SIGINT, then what it received as JSON on stdout."""
    os.nice(CLIENT_NICENESS)
    stopped = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopped.set())
    watcher = Watcher(port)
    stopped.wait()
    print(json.dumps(watcher.stop()), flush=True)
    return 0


def bench_live_view(n: int, duration: float, live: Callable[..., dict], step: Callable[[], object] = lambda: None
                    ) -> dict:
    """Part (m): ``n`` rounds of :data:`CASES` (case by case within a round); ``live(duration,
    bag=True, **fields)`` is one run's loop figures (:func:`fjm_control.bench.main.graph_figures`);
    with the view, a :class:`Watcher` in its own process reads it for the whole run. ``step()`` after each run."""
    from fjm_control.deploy.live import free_port

    runs: dict[str, list[dict]] = {name: [] for name in CASES}
    for _ in range(n):
        for name, fields in CASES.items():
            if fields.get("live"):
                port = free_port(None, 0)
                client = subprocess.Popen([sys.executable, "-m", "fjm_control.bench.live_view", str(port)],
                                          stdout=subprocess.PIPE, text=True)
                try:
                    figures = live(duration, bag=True, live=port)
                finally:
                    client.terminate()
                    try:
                        out, _ = client.communicate(timeout=30)
                    except subprocess.TimeoutExpired:
                        client.kill()
                        out, _ = client.communicate()
                figures["client"] = json.loads(out) if out.strip() else {"messages": {}, "span_s": 0.0,
                                                                        "error": f"exit {client.returncode}"}
            else:
                figures = live(duration, bag=True)
            runs[name].append(figures)
            step()
    return {"duration_s": duration, "cases": runs}


def live_view_table(res: dict) -> list[str]:
    """Part (m) as text: per case, the median over the runs of the loop figures, and what the
    client received."""
    lines = [f"The live view (separate processes, recorder; with: fjm_live and one client reading every channel), "
             f"{res['duration_s']:g} s runs, median over the runs [min, max]",
             f"  {'case':<8} {'runs':>4} {'rate Hz':>22} {'p99 us':>20} {'max us':>22} {'late':>16} "
             f"{'stale':>12} {'CPU %':>16}"]

    def col(runs: list[dict], get, fmt: str) -> str:
        return median_range([x for x in (get(r) for r in runs) if x is not None], fmt)

    for name in [n for n in CASES if n in res["cases"]]:
        runs = res["cases"][name]
        ok = [r for r in runs if "short" not in r]
        lines.append(f"  {name:<8} {len(runs):>4} {col(ok, lambda g: g['rate_hz'], '.1f'):>22} "
                     f"{col(ok, lambda g: (g['latency_us'] or {}).get('p99'), '.0f'):>20} "
                     f"{col(ok, lambda g: (g['latency_us'] or {}).get('max'), '.0f'):>22} "
                     f"{col(ok, lambda g: g['late_samples'], '.0f'):>16} "
                     f"{col(ok, lambda g: g['stale_samples'], '.0f'):>12} "
                     f"{col(ok, lambda g: g.get('cpu_pct_total'), '.0f'):>16}")
    with_view = [r for r in res["cases"].get("with", []) if "client" in r]
    if with_view:
        rates: dict[str, list[float]] = {}
        for r in with_view:
            c = r["client"]
            for topic, count in c["messages"].items():
                if c["span_s"] > 0:
                    rates.setdefault(topic, []).append(count / c["span_s"])
        lines.append("  the client received per channel, Hz (median): " + ", ".join(
            f"{t} {statistics.median(v):.0f}" for t, v in sorted(rates.items())))
        sent: dict[str, list[float]] = {}
        for r in with_view:
            for topic, c in r.get("live", {}).get("channels", {}).items():
                if c.get("rate_hz") is not None:
                    sent.setdefault(topic, []).append(c["rate_hz"])
        if sent:
            lines.append("  fjm_live took in and sent per channel, Hz (median): " + ", ".join(
                f"{t} {statistics.median(v):.0f}" for t, v in sorted(sent.items())))
        cpu = [r["cpu_pct"].get("fjm_live") for r in with_view if r.get("cpu_pct", {}).get("fjm_live") is not None]
        if cpu:
            lines.append(f"  fjm_live's own CPU: {median_range(cpu, '.0f')} % of one core (in the total above)")
    lines.append("  (late, stale: the plant's counts over the whole run; CPU: every node's, 100 = one core)")
    return lines


if __name__ == "__main__":
    raise SystemExit(watch(int(sys.argv[1])))
