"""The operator's view over HTTP: the page, two MJPEG streams, stats and controls.

Routes (every one needs the token when the server has one: ``?token=...``, an
``X-Steadyframe-Token`` header or ``Authorization: Bearer ...``):

* ``GET /`` the operator page;
* ``GET /stream/raw.mjpg``, ``GET /stream/stabilized.mjpg`` MJPEG
  (``multipart/x-mixed-replace``) streams of the newest frames;
* ``GET /snapshot/raw.jpg``, ``GET /snapshot/stabilized.jpg`` one JPEG;
* ``GET /api/stats`` live figures (JSON);
* ``POST /api/settings`` ``{"channel": "orb", "strength": 12}`` (JSON or form),
  also ``POST /api/channel`` and ``POST /api/strength``; answers the new settings.

Viewers never slow the pipeline: each request has its own thread, waits on
the newest frame and skips frames it is too slow to send; a JPEG is encoded
once per frame however many viewers there are.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

from ..types import OptionError, SteadyframeError
from ._page import PAGE

__all__ = ["LiveServer", "parse_serve", "is_loopback"]

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
BOUNDARY = "steadyframe-frame"


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def parse_serve(text: str | None) -> tuple[str, int]:
    """``HOST:PORT``, ``HOST``, ``:PORT`` or ``PORT`` -> (host, port); defaults 127.0.0.1:8080."""
    if text is None or text.strip() == "":
        return DEFAULT_HOST, DEFAULT_PORT
    t = text.strip()
    host, port = DEFAULT_HOST, str(DEFAULT_PORT)
    if t.startswith("["):  # [::1]:8080
        end = t.find("]")
        if end < 0:
            raise OptionError(f"--serve {text}: expected HOST:PORT")
        host, rest = t[1:end], t[end + 1:]
        if rest:
            if not rest.startswith(":"):
                raise OptionError(f"--serve {text}: expected HOST:PORT")
            port = rest[1:]
    elif t.isdigit():
        port = t
    elif t.count(":") == 1:
        h, port = t.split(":")
        host = h or DEFAULT_HOST
    elif ":" in t:  # bare IPv6
        host = t
    else:
        host = t
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise OptionError(f"--serve {text}: port must be 0..65535")
    return host, int(port)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    request_queue_size = 64


class LiveServer:
    """Serve a :class:`LiveSession` on ``host:port`` (port 0 picks a free one).

    Raises OptionError when ``host`` is not a loopback address and no
    ``token`` is given, and OutputError-like :class:`SteadyframeError` when the
    address cannot be bound.
    """

    def __init__(self, session, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 token: str | None = None, write_timeout: float = 10.0):
        if token is not None and not token.strip():
            token = None
        if not is_loopback(host) and token is None:
            raise OptionError(f"refusing to serve on {host} (not a loopback address) without an access token; "
                              f"give --token TOKEN, or serve on 127.0.0.1")
        self.session = session
        self.token = token
        self.write_timeout = write_timeout
        self._closing = threading.Event()
        handler = type("Handler", (_Handler,), {"live": self})
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        cls = type("Server", (_Server,), {"address_family": family})
        try:
            self.httpd = cls((host.strip("[]"), port), handler)
        except OSError as exc:
            raise SteadyframeError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.host = host
        self.port = self.httpd.server_address[1]
        self._thread: threading.Thread | None = None
        self.requests = 0
        self.denied = 0

    @property
    def url(self) -> str:
        h = f"[{self.host}]" if ":" in self.host else self.host
        base = f"http://{h}:{self.port}/"
        return base + (f"?token={self.token}" if self.token else "")

    def start(self) -> "LiveServer":
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="steadyframe-http", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._closing.set()
        self.session.hub.close()
        self.httpd.shutdown()
        self.httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def authorized(self, handler: "_Handler", query: dict) -> bool:
        if self.token is None:
            return True
        given = (query.get("token") or [None])[0] or handler.headers.get("X-Steadyframe-Token")
        auth = handler.headers.get("Authorization") or ""
        if not given and auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        return bool(given) and hmac.compare_digest(given.encode(), self.token.encode())


class _Handler(BaseHTTPRequestHandler):
    live: LiveServer
    server_version = "steadyframe-live"
    protocol_version = "HTTP/1.1"

    def log_message(self, fmt, *args) -> None:  # quiet: to the logger, not stderr
        log.debug("%s - %s", self.address_string(), fmt % args)

    # -------------------------------------------------------------- helpers
    def _send(self, code: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, code: int, doc) -> None:
        self._send(code, json.dumps(doc).encode(), "application/json")

    def _route(self):
        parts = urlsplit(self.path)
        query = parse_qs(parts.query)
        self.live.requests += 1
        if parts.path == "/favicon.ico":  # browsers ask without the page's query string
            return parts.path, query
        if not self.live.authorized(self, query):
            self.live.denied += 1
            self._json(401, {"error": "access token required (?token=... or X-Steadyframe-Token header)"})
            return None, None
        return parts.path, query

    # -------------------------------------------------------------- GET
    def do_GET(self) -> None:
        try:
            path, query = self._route()
            if path is None:
                return
            if path in ("/", "/index.html"):
                self._send(200, PAGE.encode(), "text/html; charset=utf-8")
            elif path in ("/api/stats", "/stats"):
                s = self.live.session.stats()
                s["viewers"] = sum(f["viewers"] for f in s["streams"].values())
                s["http_requests"] = self.live.requests
                s["http_denied"] = self.live.denied
                self._json(200, s)
            elif path in ("/stream/raw.mjpg", "/stream/stabilized.mjpg"):
                self._stream(path.rsplit("/", 1)[1].split(".")[0])
            elif path in ("/snapshot/raw.jpg", "/snapshot/stabilized.jpg"):
                latest = self.live.session.hub[path.rsplit("/", 1)[1].split(".")[0]].latest()
                if latest is None:
                    self._json(503, {"error": "no frame yet"})
                else:
                    self._send(200, latest[1], "image/jpeg")
            elif path == "/favicon.ico":
                self._send(204, b"", "image/x-icon")
            else:
                self._json(404, {"error": f"no such page: {path}"})
        except (BrokenPipeError, ConnectionResetError, socket.timeout, TimeoutError):
            self.close_connection = True

    do_HEAD = do_GET

    def _stream(self, name: str) -> None:
        feed = self.live.session.hub[name]
        with feed.cv:
            feed.requests += 1
            feed.viewers += 1
        self.close_connection = True
        try:
            self.connection.settimeout(self.live.write_timeout)
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.send_header("Cache-Control", "no-store, no-cache, must-revalidate")
            self.send_header("Pragma", "no-cache")
            self.send_header("Connection", "close")
            self.end_headers()
            seq = 0
            first = feed.latest()  # show the newest frame at once, then every new one
            while not self.live._closing.is_set():
                got = first if first is not None else feed.next(seq, timeout=1.0)
                first = None
                if got is None:
                    if feed.closed:
                        break
                    continue
                seq, jpeg = got
                self.wfile.write(b"--" + BOUNDARY.encode() + b"\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                 + str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
                self.wfile.flush()
                with feed.cv:
                    feed.frames_sent += 1
        finally:
            with feed.cv:
                feed.viewers -= 1

    # -------------------------------------------------------------- POST
    def do_POST(self) -> None:
        try:
            path, query = self._route()
            if path is None:
                return
            if path not in ("/api/settings", "/api/channel", "/api/strength"):
                self._json(404, {"error": f"no such endpoint: {path}"})
                return
            n = int(self.headers.get("Content-Length") or 0)
            if n > 65536:
                self._json(413, {"error": "request too large"})
                return
            raw = self.rfile.read(n) if n else b""
            body: dict = {}
            ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip()
            try:
                if raw and ctype == "application/json":
                    body = json.loads(raw.decode())
                    if not isinstance(body, dict):
                        raise ValueError("expected a JSON object")
                elif raw:
                    body = {k: v[0] for k, v in parse_qs(raw.decode()).items()}
            except (ValueError, UnicodeDecodeError) as exc:
                self._json(400, {"error": f"bad request body: {exc}"})
                return
            for k in ("channel", "strength"):
                if k not in body and k in query:
                    body[k] = query[k][0]
            if path == "/api/channel" and "value" in body:
                body["channel"] = body.pop("value")
            if path == "/api/strength" and "value" in body:
                body["strength"] = body.pop("value")
            unknown = set(body) - {"channel", "strength", "token"}
            if unknown:
                self._json(400, {"error": f"unknown setting(s): {', '.join(sorted(unknown))}"})
                return
            if body.get("channel") is None and body.get("strength") is None:
                self._json(400, {"error": "give channel and/or strength"})
                return
            try:
                new = self.live.session.apply(channel=body.get("channel"), strength=body.get("strength"))
            except OptionError as exc:
                self._json(400, {"error": str(exc)})
                return
            log.info("settings changed from %s: %s", self.address_string(), new)
            self._json(200, new)
        except (BrokenPipeError, ConnectionResetError, socket.timeout, TimeoutError):
            self.close_connection = True
