"""Headless Chromium driven through its DevTools protocol, with the standard library only: a minimal websocket
client (RFC 6455) and one page's DevTools session. ``tests/test_html.py`` opens the web leaderboard with it, and
``studies/page_screenshots.py`` takes the page's screenshots in ``docs/``.

Chromium is Debian's ``chromium`` (``make test`` installs it: ``apt-get install -y chromium``)."""

from __future__ import annotations

import base64
import contextlib
import http.client
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class WebSocket:
    """A client websocket: text frames out (masked), frames in (ping and pong skipped)."""

    def __init__(self, url: str, timeout: float = 30.0) -> None:
        m = re.fullmatch(r"ws://([^/:]+):(\d+)(/.*)", url)
        assert m, url
        self.sock = socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {m.group(3)} HTTP/1.1\r\nHost: {m.group(1)}:{m.group(2)}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            assert chunk, "the DevTools socket closed during the handshake"
            head += chunk
        assert head.split(b"\r\n", 1)[0].split()[1] == b"101", head[:200]
        self.buf = head.split(b"\r\n\r\n", 1)[1]

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 16)
            assert chunk, "the DevTools socket closed"
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def send(self, text: str) -> None:
        data = text.encode()
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else
                                bytes([0x80 | 126]) + struct.pack(">H", n) if n < 1 << 16 else
                                bytes([0x80 | 127]) + struct.pack(">Q", n))
        mask = os.urandom(4)
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def recv(self) -> str:
        parts = []
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            payload = self._read(n)  # the server's frames are not masked
            if b0 & 0x0F in (0x9, 0xA):  # ping / pong: not data
                continue
            parts.append(payload)
            if b0 & 0x80:
                return b"".join(parts).decode()


class DevTools:
    """One page's DevTools session: ``call`` waits for its reply, the events on the way are kept."""

    def __init__(self, ws_url: str) -> None:
        self.ws, self.next_id, self.events = WebSocket(ws_url), 0, []

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                assert "error" not in msg, msg
                return msg["result"]
            self.events.append(msg)

    def wait_for(self, method: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not any(e.get("method") == method for e in self.events):
            assert time.monotonic() < end, f"no {method} within {timeout} s"
            self.events.append(json.loads(self.ws.recv()))

    def evaluate(self, expression: str) -> Any:
        """The JSON value of a JavaScript expression in the page."""
        out = self.call("Runtime.evaluate", expression=f"JSON.stringify({expression})")
        return json.loads(out["result"]["value"])

    def open(self, url: str) -> None:
        """Load ``url`` with the runtime, log, network and page domains on; the events of the load are kept."""
        for domain in ("Runtime", "Log", "Network", "Page"):
            self.call(f"{domain}.enable")
        self.events.clear()
        self.call("Page.navigate", url=url)
        self.wait_for("Page.loadEventFired")
        deadline = time.monotonic() + 20.0  # a poll with a generous deadline, not a fixed wait
        while self.evaluate("document.readyState") != "complete" and time.monotonic() < deadline:
            time.sleep(0.05)
        self.call("Runtime.evaluate", expression="1")  # collect what arrived meanwhile


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "chromium is not installed: `make test` installs it (apt-get install -y chromium)"
    return exe


@contextlib.contextmanager
def open_chromium(profile: str | Path, width: int = 1280, height: int = 1800) -> Iterator[DevTools]:
    """A headless Chromium with a fresh profile folder, and its first page's DevTools session; killed on exit."""
    proc = subprocess.Popen([chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             f"--window-size={width},{height}", "about:blank"], stderr=subprocess.PIPE, text=True)
    try:
        end, url = time.monotonic() + 60, None
        while url is None:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, f"chromium exited with {proc.returncode} before it listened"
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            url = m.group(1) if m else None
            assert time.monotonic() < end, "chromium did not start its DevTools server within 60 s"
        host, port = re.match(r"ws://([^/:]+):(\d+)/", url).groups()
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        conn.request("GET", "/json/list")
        pages = [t for t in json.loads(conn.getresponse().read()) if t["type"] == "page"]
        assert pages, "chromium opened no page"
        yield DevTools(pages[0]["webSocketDebuggerUrl"])
    finally:
        proc.kill()
        proc.wait(timeout=30)
