"""The operator's view over HTTP: the page, two MJPEG streams, live figures and controls.

Routes:

* ``GET /`` the operator page;
* ``GET /stream/raw.mjpg``, ``GET /stream/stabilized.mjpg`` MJPEG
  (``multipart/x-mixed-replace``) streams of the newest frames;
* ``GET /snapshot/raw.jpg``, ``GET /snapshot/stabilized.jpg`` one JPEG;
* ``GET /api/stats`` live figures (JSON), ``GET /ws`` the same pushed over a
  WebSocket every ``stats_interval`` seconds;
* ``GET /api/channels`` every channel and whether it can run here;
* ``POST /api/settings`` ``{"channel": "orb", "strength": 12}`` (JSON only);
  answers the new settings, or 4xx with ``{"error": ...}``.

The server runs on aiohttp (``_http.py``) in a thread of its own with its own
event loop.  Everything that could block (the session's figures, a settings
change, JPEG encoding) runs on a fixed set of helper threads, so the
stabilization worker never waits for a client and the thread count does not
grow with clients.  ``docs/live.md`` states the security model and the limits.
"""

from __future__ import annotations

import math
import socket

from ..types import OptionError, SteadyframeError
from ._channels import channel_availability
from ._page import render_page
from ._security import check_token, cookie_name, default_allowed_names, is_loopback, new_token
from ._settings import json_safe

__all__ = ["LiveServer", "parse_serve", "is_loopback"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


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


class LiveServer:
    """Serve a :class:`LiveSession` on ``host:port`` (port 0 picks a free one).

    ``token=True`` (the default) makes a random session token, a string sets
    one, ``None`` serves without one, which is refused (OptionError) unless
    ``host`` is a loopback address.  ``allowed_hosts`` adds names accepted in
    the ``Host`` header (IP literals, ``localhost`` and this machine's names
    always are).  Connections beyond ``max_connections`` are answered 503;
    a connection that sends no complete request within ``request_timeout``
    seconds, stays idle for ``keepalive_timeout`` seconds, or leaves output
    unsent for ``write_timeout`` seconds is closed.

    The address is bound here (SteadyframeError if it cannot be); the
    server runs from :meth:`start` to :meth:`close`.
    """

    def __init__(self, session, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 token: str | bool | None = True, allowed_hosts=(), max_connections: int = 64,
                 request_timeout: float = 10.0, keepalive_timeout: float = 15.0, write_timeout: float = 10.0,
                 stats_interval: float = 0.5):
        if token is True:
            token = new_token()
        elif token is False or token is None:
            token = None
            if not is_loopback(host):
                raise OptionError(f"refusing to serve on {host} (not a loopback address) without an access "
                                  f"token; give --token TOKEN (or none, for a random one), or serve on 127.0.0.1")
        else:
            token = check_token(token)
        for name, v in (("max_connections", max_connections), ("request_timeout", request_timeout),
                        ("keepalive_timeout", keepalive_timeout), ("write_timeout", write_timeout),
                        ("stats_interval", stats_interval)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"{name} must be > 0, got {v!r}")
        self.session = session
        self.token: str | None = token
        self.host = host
        self.max_connections = int(max_connections)
        self.request_timeout = float(request_timeout)
        self.keepalive_timeout = float(keepalive_timeout)
        self.write_timeout = float(write_timeout)
        self.stats_interval = float(stats_interval)
        self.allowed_names = default_allowed_names(host) | {str(h).lower().rstrip(".") for h in allowed_hosts}
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host.strip("[]"), port))
        except OSError as exc:
            sock.close()
            raise SteadyframeError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.sock = sock
        self.port: int = sock.getsockname()[1]
        self.cookie = cookie_name(self.port)
        self.channels = channel_availability()
        self.page = render_page(self.channels).encode()
        self._http = None
        self._closed = False

    @property
    def url(self) -> str:
        """The page's address, with the token when there is one (print it for the operator)."""
        h = f"[{self.host}]" if ":" in self.host else self.host
        base = f"http://{h}:{self.port}/"
        return base + (f"?token={self.token}" if self.token else "")

    @property
    def connections(self) -> int:
        """Connections open now."""
        return self._http.connections if self._http is not None else 0

    def start(self) -> "LiveServer":
        """Start serving in a thread of its own (returns self)."""
        if self._closed:
            raise SteadyframeError("this server has been closed")
        if self._http is None:
            from ._http import HttpRuntime

            try:
                self._http = HttpRuntime(self)
            except BaseException:
                self.close()
                raise
        return self

    def close(self) -> None:
        """Stop serving and release the port and every thread of the server (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._http is not None:
            self._http.close()
        self.sock.close()

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def stats(self) -> dict:
        """The session's figures plus the server's own (blocking: not for the event loop)."""
        s = self.session.stats()
        s["viewers"] = sum(f["viewers"] for f in s["streams"].values())
        h = self._http
        for key, attr in (("http_requests", "requests"), ("http_denied", "denied"), ("http_refused", "refused"),
                          ("http_dropped", "dropped"), ("http_connections", "connections"),
                          ("ws_clients", "ws_clients"), ("ws_opened", "ws_opened")):
            s[key] = getattr(h, attr) if h is not None else 0
        return json_safe(s)
