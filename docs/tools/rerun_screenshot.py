"""Screenshot of a Rerun recording in the web viewer, with headless Chromium (not a test).

Serves ``FILE.rrd`` with the Rerun web viewer on 127.0.0.1 (``rerun FILE.rrd --serve-web
--bind 127.0.0.1``), opens it in headless Chromium (software WebGL: SwiftShader),
waits until the viewer has loaded, and saves a PNG through the Chrome DevTools protocol (a
minimal stdlib WebSocket client below, so nothing else needs installing)::

    python docs/tools/rerun_screenshot.py runs/l4/episode.rrd docs/img/rerun_level4.png --wait 60

The viewer opens at the end of the recording (the blueprint cannot set the time cursor), so
record up to the moment you want to show (``--duration``). Chromium is Debian's ``chromium``
package; the network stays closed (no background networking, no component updates, a fresh
profile).
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from bt_manip.episodes.recording import rerun_executable

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


class _WebSocket:
    """Just enough of RFC 6455 for the DevTools protocol: masked text frames out, frames in."""

    def __init__(self, url: str) -> None:
        assert url.startswith("ws://"), url
        host_port, _, path = url[len("ws://") :].partition("/")
        host, _, port = host_port.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=120)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        response = b""
        while b"\r\n\r\n" not in response:
            response += self.sock.recv(4096)
        if b" 101 " not in response.split(b"\r\n", 1)[0]:
            raise RuntimeError(f"websocket upgrade refused: {response[:200]!r}")
        self._buffer = response.split(b"\r\n\r\n", 1)[1]
        self._next_id = 0

    def _read(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise RuntimeError("websocket closed")
            self._buffer += chunk
        data, self._buffer = self._buffer[:n], self._buffer[n:]
        return data

    def send(self, text: str) -> None:
        payload = text.encode()
        header = bytes([0x81])
        n = len(payload)
        if n < 126:
            header += bytes([0x80 | n])
        elif n < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            header += bytes([0x80 | 127]) + struct.pack(">Q", n)
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(header + mask + masked)

    def receive(self) -> str:
        message = b""
        while True:
            first, second = self._read(2)
            n = second & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            message += self._read(n)
            if first & 0x80:  # FIN
                return message.decode()

    def call(self, method: str, **params: object) -> dict:
        self._next_id += 1
        self.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.receive())
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})


def _wait_for(url: str, timeout_s: float) -> bytes:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                return response.read()
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd", help="the .rrd file to show")
    parser.add_argument("png", help="where to write the screenshot")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds to let it load")
    parser.add_argument("--size", default="1600,900", help="window size W,H [px]")
    parser.add_argument("--web-port", type=int, default=9190)
    parser.add_argument("--grpc-port", type=int, default=9977)
    parser.add_argument("--debug-port", type=int, default=9333)
    args = parser.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("rerun_screenshot: chromium not found (apt-get install chromium)", file=sys.stderr)
        return 1
    server = subprocess.Popen(
        [rerun_executable(), args.rrd, "--serve-web", "--bind", "127.0.0.1"]
        + ["--web-viewer-port", str(args.web_port), "--port", str(args.grpc_port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    profile = tempfile.mkdtemp(prefix="rerun-shot-chromium-")
    browser = None
    try:
        viewer = f"http://127.0.0.1:{args.web_port}"
        _wait_for(viewer, 60)
        url = f"{viewer}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{args.grpc_port}%2Fproxy"
        browser = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}"]
            + [f"--window-size={args.size}", f"--remote-debugging-port={args.debug_port}", url],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        pages = json.loads(_wait_for(f"http://127.0.0.1:{args.debug_port}/json", 60))
        page = next(p for p in pages if p.get("type") == "page")
        socket_ = _WebSocket(page["webSocketDebuggerUrl"])
        time.sleep(args.wait)
        shot = socket_.call("Page.captureScreenshot", format="png")
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        Path(args.png).write_bytes(base64.b64decode(shot["data"]))
        print(f"wrote {args.png}")
    finally:
        for process in (browser, server):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)
        shutil.rmtree(profile, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
