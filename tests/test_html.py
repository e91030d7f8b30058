"""The web leaderboard in a real headless Chromium (Debian's ``chromium``, installed by ``make test``): the page
loads with no console error and no request off the machine, every image loads, and a screenshot shows the tables.
Chromium is driven through its DevTools protocol, over a small websocket client written here with the standard
library. The test fails, not skips, when Chromium cannot start."""

from __future__ import annotations

import base64
import http.client
import io
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import time

import pytest

from swarm_env.evaluation import suites
from swarm_env.evaluation.html import animation_pair, is_page_file, write_html

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


# ------------------------------------------------------------------ a minimal websocket client (RFC 6455)
class WebSocket:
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

    def call(self, method: str, **params):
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


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "chromium is not installed: `make test` installs it (apt-get install -y chromium)"
    return exe


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    profile = tmp_path_factory.mktemp("chromium-profile")
    proc = subprocess.Popen([chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             "--window-size=1280,1800", "about:blank"], stderr=subprocess.PIPE, text=True)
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


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A tiny board (one episode per variant, two scripted policies) and its page."""
    root = tmp_path_factory.mktemp("board")
    result = suites.run_leaderboard("quick", root / "board", policies=["alg2", "hold"], episodes=1, progress=False)
    index = write_html(result, root / "site")
    return index, result


def test_the_page_is_self_contained(page):
    index, result = page
    text = index.read_text()
    assert not re.search(r"""(src|href)=['"](https?:)?//""", text), "the page must name no network resource"
    srcs = re.findall(r"src='([^']+)'", text)
    assert srcs and all((index.parent / s).is_file() for s in srcs)
    assert all(is_page_file(p.name) for p in index.parent.iterdir())
    assert {"poi_formation.png", "profile_all-scenarios.png", "anim_all-scenarios.gif"} <= set(srcs)
    assert result["command"] in text.replace("&#x27;", "'").replace("&quot;", '"')
    for p in ("alg2", "hold"):
        assert f"<td>{p}</td>" in text
    assert "source sha256" in text and result["provenance"]["git_commit"] in text
    assert "alg2 on " in text  # the animation's caption: the strongest scripted policy (no learned one ran)


def test_the_animation_shows_the_best_learned_and_the_strongest_scripted_policy():
    rows = [{"policy": p} for p in ("oracle", "agents/checkpoints/ppo_v1.zip", "alg2", "ppo", "runs/mine.zip")]
    assert animation_pair(rows) == ["agents/checkpoints/ppo_v1.zip", "oracle"]  # a checkpoint by path is learned
    assert animation_pair(rows[2:]) == ["ppo", "alg2"]
    assert animation_pair([{"policy": "hold"}]) == ["hold"]


def test_the_page_loads_in_headless_chromium_with_no_error_and_every_image(browser, page, tmp_path):
    index, _ = page
    browser.call("Runtime.enable")
    browser.call("Log.enable")
    browser.call("Network.enable")
    browser.call("Page.enable")
    browser.events.clear()
    browser.call("Page.navigate", url=index.as_uri())
    browser.wait_for("Page.loadEventFired")
    time.sleep(0.5)
    browser.call("Runtime.evaluate", expression="1")  # collect what arrived meanwhile
    errors = [e for e in browser.events if e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert"))
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")
              or e.get("method") == "Network.loadingFailed"]
    assert not errors, errors
    requested = [e["params"]["request"]["url"] for e in browser.events
                 if e.get("method") == "Network.requestWillBeSent"]
    assert requested and all(u.startswith("file://") for u in requested), requested
    images = json.loads(browser.call("Runtime.evaluate", expression=(
        "JSON.stringify(Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, i.naturalWidth]))"
    ))["result"]["value"])
    assert len(images) >= 3 and all(done and width > 0 for _, done, width in images), images
    # the tables are drawn in the first screen
    tops = json.loads(browser.call("Runtime.evaluate", expression=(
        "JSON.stringify(Array.from(document.querySelectorAll('table')).map(t => t.getBoundingClientRect().top))"
    ))["result"]["value"])
    assert tops and tops[0] < 1000
    shot = base64.b64decode(browser.call("Page.captureScreenshot", format="png")["data"])
    from PIL import Image

    img = Image.open(io.BytesIO(shot)).convert("L")
    w, h = img.size
    band = img.crop((0, int(tops[0]), w, min(h, int(tops[0]) + 120)))
    lo, hi = band.getextrema()
    assert hi - lo > 100, "the table's rows should show as dark text on a light page"
    (tmp_path / "screenshot.png").write_bytes(shot)


def test_chromium_screenshot_flag_writes_the_page(page, tmp_path):
    index, _ = page
    out = tmp_path / "shot.png"
    subprocess.run([chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={out}",
                    "--window-size=1200,1400", index.as_uri()], check=True, capture_output=True, timeout=120)
    from PIL import Image

    assert Image.open(out).size == (1200, 1400)
