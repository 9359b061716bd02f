"""Serving a recording to Rerun's web viewer in a browser, over one HTTP port.

One server on ``host:port`` answers everything the browser asks for:

- ``/recording.rrd``: the recording file, which the viewer reads over HTTP (its ``?url=`` query);
- ``/`` without a query: a redirect to ``/?url=<this server>/recording.rrd``, so the address to open is
  just ``http://localhost:PORT/``, whatever host name the browser reaches the server by (an ssh tunnel);
- anything else: the web viewer's own page, script and WebAssembly, fetched from the web viewer server
  that rerun-sdk embeds (``rr.serve_web_viewer``), started on a free port of its own and reached only
  through this one.

So one forwarded port is enough (``ssh -L PORT:localhost:PORT user@host``), and the recording is read
whole from its file, not buffered in a gRPC server with a memory limit.
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import http.client
import shutil
import socket
import threading
import time
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

DEFAULT_PORT = 9090
"""The port the server listens on unless told otherwise (Rerun's own default for its web viewer)."""
RECORDING = "/recording.rrd"
"""Where the server serves the recording."""
GZIP_FROM = 100_000
"""Viewer assets of this many bytes or more go gzipped to a browser that accepts it: the WebAssembly, 49 MB,
is 18 MB so, which matters through an ssh tunnel (Rerun's server sends it as it is)."""
_HOP_BY_HOP = {"connection", "keep-alive", "transfer-encoding", "te", "trailer", "upgrade", "content-length"}
"""Response headers of the viewer's server that are not passed on (this server sets its own length)."""


class PortError(ValueError):
    """The port is out of range, in use, or not ours to listen on."""


class RecordingServer(ThreadingHTTPServer):
    """An HTTP server for one recording and Rerun's web viewer (see the module's docstring).

    Args:
        recording: The ``.rrd`` file to serve.
        port: The TCP port to listen on (0: a free one, see ``port`` afterwards).
        host: The address to listen on; the default, the loopback interface, is reached from another machine
            through an ssh tunnel.
    """

    daemon_threads = True  # a browser's open connection does not keep the process alive after Ctrl-C
    allow_reuse_address = True  # a port left in TIME_WAIT by a server just stopped can be listened on again

    def __init__(self, recording: Path, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> None:
        if not 0 <= port <= 65535:
            raise PortError(f"{port} is out of range: a TCP port is 1 to 65535 (0: any free port)")
        self.recording = recording
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortError(f"{port} is in use: choose another, e.g. --port {port + 1}, or --port 0") from None
            if exc.errno == errno.EACCES:
                raise PortError(
                    f"{port}: not allowed to listen on it (below 1024 needs root): choose >= 1024"
                ) from None
            raise PortError(f"{port}: cannot listen on {host}: {exc.strerror}") from None
        self.assets_port = _start_assets_server()
        self._gzipped: dict[str, bytes] = {}
        self._gzip_lock = threading.Lock()

    def gzipped(self, key: str, body: bytes) -> bytes:
        """``body`` gzipped (level 1: 1 to 2 s for the WebAssembly, once per server), cached under ``key``."""
        with self._gzip_lock:
            if key not in self._gzipped:
                self._gzipped[key] = gzip.compress(body, compresslevel=1, mtime=0)
            return self._gzipped[key]

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        """The address to open in a browser on this machine (or at the near end of an ssh tunnel)."""
        return f"http://localhost:{self.port}/"


def _start_assets_server(attempts: int = 5) -> int:
    """Start rerun-sdk's web viewer server (its page, script and WebAssembly, no data) on a free port of the
    loopback interface's numbering and return that port. The port is picked by the OS and handed to Rerun,
    which raises if another process took it in between: then try another."""
    import rerun as rr

    for attempt in range(attempts):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        try:
            rr.serve_web_viewer(web_port=port, open_browser=False)
        except RuntimeError:
            if attempt == attempts - 1:
                raise
            continue
        return port
    raise AssertionError("unreachable")


class _Handler(BaseHTTPRequestHandler):
    server: RecordingServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: object) -> None:
        """Quiet: the command's own output says where to look; one line per asset would bury it."""

    def do_GET(self) -> None:
        parts = urllib.parse.urlsplit(self.path)
        if parts.path == RECORDING:
            self._send_recording()
        elif parts.path == "/" and "url" not in urllib.parse.parse_qs(parts.query):
            host = self.headers.get("Host") or f"localhost:{self.server.port}"
            kept = urllib.parse.parse_qsl(parts.query)  # e.g. theme=dark
            query = urllib.parse.urlencode([("url", f"http://{host}{RECORDING}"), *kept])
            self.send_response(302)
            self.send_header("Location", f"/?{query}")
            self.send_header("Content-Length", "0")
            self.end_headers()
        else:
            self._relay()

    def _send_recording(self) -> None:
        path = self.server.recording
        try:
            file = path.open("rb")
        except OSError as exc:
            self.send_error(404, f"{path}: {exc.strerror}")
            return
        with file:
            self.send_response(200)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Content-Length", str(path.stat().st_size))
            self.send_header("Cache-Control", "no-store")  # a new run may replace the file
            self.end_headers()
            with contextlib.suppress(ConnectionError):  # the browser went away
                shutil.copyfileobj(file, self.wfile, 1 << 20)

    def _relay(self) -> None:
        """The web viewer's asset at this path, from Rerun's server (retried for a second while it starts)."""
        headers = {k: v for k, v in self.headers.items() if k.lower() == "accept"}
        deadline = time.monotonic() + 1.0
        while True:
            conn = http.client.HTTPConnection("127.0.0.1", self.server.assets_port, timeout=30)
            try:
                conn.request("GET", self.path, headers=headers)
                reply = conn.getresponse()
                body = reply.read()
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    self.send_error(502, "Rerun's web viewer server is not answering")
                    return
                time.sleep(0.05)
            finally:
                conn.close()
        encoded = reply.getheader("Content-Encoding") is not None
        gzip_ok = "gzip" in (self.headers.get("Accept-Encoding") or "")
        if reply.status == 200 and not encoded and gzip_ok and len(body) >= GZIP_FROM:
            body, encoded = self.server.gzipped(self.path, body), True
        self.send_response(reply.status)
        for name, value in reply.getheaders():
            if name.lower() not in _HOP_BY_HOP:
                self.send_header(name, value)
        if encoded and reply.getheader("Content-Encoding") is None:
            self.send_header("Content-Encoding", "gzip")
            self.send_header("Vary", "Accept-Encoding")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        with contextlib.suppress(ConnectionError):
            self.wfile.write(body)
