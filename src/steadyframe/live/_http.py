"""The operator server's HTTP side, on aiohttp: connections, timeouts, routes, streams, WebSocket.

:class:`HttpRuntime` runs aiohttp's low-level server on an event loop in a
thread of its own, for one :class:`~steadyframe.live.LiveServer` (which holds
the settings, the bound socket and the token).  Imported when a server
starts, so ``import steadyframe.live`` does not load aiohttp.
"""

from __future__ import annotations

import asyncio
import json
import logging
import socket
import threading
import time

from aiohttp import web

from ..types import SteadyframeError
from ._security import host_allowed, origin_allowed, token_matches
from ._settings import MAX_BODY, BadRequest, json_safe, parse_settings
from ._workers import Busy, Workers

__all__ = ["HttpRuntime", "BOUNDARY"]

log = logging.getLogger(__name__)

BOUNDARY = "steadyframe-frame"
FEEDS = ("raw", "stabilized")
#: Kernel send buffer of a stream connection: small, so a stalled viewer shows up as unsent bytes soon.
STREAM_SNDBUF = 256 * 1024

_SECURITY_HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
    "Content-Security-Policy": "default-src 'self'; img-src 'self'; connect-src 'self'; "
                               "style-src 'unsafe-inline'; script-src 'unsafe-inline'; frame-ancestors 'none'",
}


class _ProtocolLog(logging.LoggerAdapter):
    """aiohttp's per-connection logger, one level down: a malformed request from a client (answered
    400 by aiohttp) is the client's problem, logged at debug without a traceback, never printed."""

    def exception(self, msg, *args, exc_info=True, **kwargs) -> None:
        self.debug(msg, *args, **kwargs)

    def error(self, msg, *args, **kwargs) -> None:
        kwargs.pop("exc_info", None)
        self.debug(msg, *args, **kwargs)

    def warning(self, msg, *args, **kwargs) -> None:
        kwargs.pop("exc_info", None)
        self.debug(msg, *args, **kwargs)


class _Conn:
    """What the server tracks of one connection."""

    __slots__ = ("opened", "served", "over", "last_buffer", "last_progress")

    def __init__(self, now: float, over: bool):
        self.opened = now
        self.served = False
        self.over = over
        self.last_buffer = 0
        self.last_progress = now


class _BoundedServer(web.Server):
    """aiohttp's low-level server, counting connections: over the limit they are answered 503."""

    def __init__(self, handler, live: "HttpRuntime", **kwargs):
        super().__init__(handler, **kwargs)
        self._live = live

    def connection_made(self, handler, transport) -> None:
        super().connection_made(handler, transport)
        live = self._live
        n = len(self._connections)
        if n > 2 * live.max_connections:  # far over the limit: no answer, close at once
            live.refused += 1
            transport.abort()
            return
        live._conns[handler] = _Conn(self._loop.time(), over=n > live.max_connections)

    def connection_lost(self, handler, exc=None) -> None:
        super().connection_lost(handler, exc)
        self._live._conns.pop(handler, None)


class _Pump:
    """Carries the newest JPEG of one feed from the session to the event loop (one thread per feed).

    The thread waits on the feed only while someone watches, and encodes each
    frame once (in :class:`~steadyframe.live.FrameHub`) however many viewers.
    """

    def __init__(self, feed, loop: asyncio.AbstractEventLoop):
        self.feed = feed
        self.loop = loop
        self.wanted = threading.Event()
        self.stop = threading.Event()
        self.viewers = 0  # loop side
        self.latest: tuple[int, bytes] | None = None  # loop side
        self.ended = False
        self._changed = asyncio.Event()
        self.thread = threading.Thread(target=self._run, name=f"steadyframe-http-{feed.name}", daemon=True)

    def _run(self) -> None:
        seq = 0
        while not self.stop.is_set():
            if not self.wanted.wait(0.5):
                continue
            try:
                got = self.feed.next(seq, timeout=0.5)
            except Exception:  # an encoder failure: skip the frame, never end the pump
                log.exception("encoding a %s frame failed", self.feed.name)
                time.sleep(0.1)
                continue
            if got is None:
                if self.feed.closed:
                    self._call(self._end)
                    return
                continue
            seq = got[0]
            self._call(self._publish, got)

    def _call(self, fn, *args) -> None:
        try:
            self.loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # loop closed
            self.stop.set()

    def _notify(self) -> None:
        ev, self._changed = self._changed, asyncio.Event()
        ev.set()

    def _publish(self, got) -> None:
        self.latest = got
        self._notify()

    def _end(self) -> None:
        self.ended = True
        self._notify()

    def add_viewer(self) -> None:
        self.viewers += 1
        self.wanted.set()

    def remove_viewer(self) -> None:
        self.viewers -= 1
        if self.viewers <= 0:
            self.viewers = 0
            self.wanted.clear()
            self.latest = None  # the next viewer starts from the newest frame, not a stale one

    async def newer(self, seq: int, timeout: float) -> tuple[int, bytes] | None:
        """The newest frame if newer than ``seq``, waiting up to ``timeout``; None otherwise."""
        if self.latest is not None and self.latest[0] > seq:
            return self.latest
        if self.ended:
            return None
        ev = self._changed
        try:
            await asyncio.wait_for(ev.wait(), timeout)
        except asyncio.TimeoutError:
            return None
        if self.latest is not None and self.latest[0] > seq:
            return self.latest
        return None

    def wake(self) -> None:
        self._notify()


class HttpRuntime:
    """The running HTTP side of ``live`` (a LiveServer): started by the constructor, ended by :meth:`close`.

    Counters (``requests``, ``denied``, ``refused``, ``dropped``,
    ``ws_opened``) and the open ``connections`` are read by
    ``LiveServer.stats()``.
    """

    def __init__(self, live):
        self.live = live
        self.session = live.session
        self.token = live.token
        self.max_connections = live.max_connections
        self.request_timeout = live.request_timeout
        self.keepalive_timeout = live.keepalive_timeout
        self.write_timeout = live.write_timeout
        self.stats_interval = live.stats_interval
        self._names = live.allowed_names
        self._cookie = live.cookie
        self._channels = live.channels
        self._page = live.page
        self._workers: Workers | None = None
        self._pumps: dict[str, _Pump] = {}
        self._conns: dict = {}
        self._ws: dict = {}  # WebSocketResponse -> transport
        self._tasks: list[asyncio.Task] = []
        self._runner: web.BaseRunner | None = None
        self._settings_lock: asyncio.Lock | None = None
        self._settings_waiting = 0
        self._closing = False
        self.requests = self.denied = self.refused = self.dropped = self.ws_opened = 0
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name="steadyframe-http", daemon=True)
        self._thread.start()
        try:
            asyncio.run_coroutine_threadsafe(self._setup(live.sock), loop).result(timeout=10)
        except BaseException:
            self.close()
            raise

    @property
    def connections(self) -> int:
        return len(self._conns)

    @property
    def ws_clients(self) -> int:
        return len(self._ws)

    async def _setup(self, sock) -> None:
        loop = asyncio.get_running_loop()
        self._settings_lock = asyncio.Lock()
        self._workers = Workers(2, "steadyframe-http-work")
        self._pumps = {name: _Pump(self.session.hub[name], loop) for name in FEEDS}
        for p in self._pumps.values():
            p.thread.start()
        server = _BoundedServer(self._dispatch, self, handler_cancellation=True, access_log=None,
                                logger=_ProtocolLog(logging.getLogger(__name__ + ".protocol"), {}),
                                keepalive_timeout=self.keepalive_timeout, max_line_size=8190,
                                max_field_size=8190, max_headers=64, lingering_time=1.0)
        self._runner = web.ServerRunner(server, handle_signals=False, shutdown_timeout=2.0)
        await self._runner.setup()
        site = web.SockSite(self._runner, sock, backlog=128)
        await site.start()
        self._tasks = [loop.create_task(self._watchdog()), loop.create_task(self._broadcast())]

    async def _teardown(self) -> None:
        self._closing = True
        for p in self._pumps.values():
            p.wake()
        for t in self._tasks:
            t.cancel()
        for ws in list(self._ws):
            try:
                await asyncio.wait_for(ws.close(), 1.0)
            except Exception:
                pass
        if self._runner is not None:
            await self._runner.cleanup()

    def close(self) -> None:
        """Close every connection, stop the loop and join the server's threads."""
        loop = self._loop
        if loop.is_closed():
            return
        try:
            asyncio.run_coroutine_threadsafe(self._teardown(), loop).result(timeout=10)
        except Exception as exc:  # a teardown that fails still stops the loop below
            log.debug("server teardown: %s", exc)
        loop.call_soon_threadsafe(loop.stop)
        self._thread.join(timeout=5)
        if not self._thread.is_alive():
            loop.close()
        for p in self._pumps.values():
            p.stop.set()
            p.wanted.set()
        for p in self._pumps.values():
            if p.thread.ident is not None:
                p.thread.join(timeout=5)
        if self._workers is not None:
            self._workers.close()

    # ------------------------------------------------------------------ background tasks
    async def _watchdog(self) -> None:
        """Close connections that never send a request, or whose output does not drain."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(0.25)
            try:
                self._sweep(loop.time())
            except Exception:  # never let the watchdog die
                log.exception("operator server watchdog")

    def _sweep(self, now: float) -> None:
        """Abort connections past their request deadline, or whose unsent output has not shrunk."""
        for handler, c in list(self._conns.items()):
            t = handler.transport
            if t is None or t.is_closing():
                continue
            if not c.served and now - c.opened > self.request_timeout:
                self.dropped += 1
                t.abort()
                continue
            buf = t.get_write_buffer_size()
            if buf == 0 or buf < c.last_buffer:
                c.last_progress = now
            elif now - c.last_progress > self.write_timeout:
                log.info("dropping a client that has not read for %.0f s", self.write_timeout)
                self.dropped += 1
                t.abort()
                continue
            c.last_buffer = buf

    async def _broadcast(self) -> None:
        """Push the live figures to every WebSocket client; a client still behind skips a round."""
        while True:
            await asyncio.sleep(self.stats_interval)
            if not self._ws:
                continue
            try:
                text = await self._workers.call(self._stats_text)
            except Busy:
                continue
            except Exception:
                log.exception("operator server: figures failed")
                continue
            for ws, transport in list(self._ws.items()):
                if ws.closed or transport is None or transport.is_closing():
                    continue
                if transport.get_write_buffer_size() > 0:
                    continue
                try:
                    await ws.send_str(text)
                except (ConnectionError, RuntimeError):
                    pass

    def _stats_text(self) -> str:
        return json.dumps(self.live.stats())

    # ------------------------------------------------------------------ responses
    @staticmethod
    def _json(status: int, doc, *, close: bool = False) -> web.Response:
        r = web.Response(status=status, body=json.dumps(json_safe(doc)).encode(), content_type="application/json",
                         headers=_SECURITY_HEADERS)
        if close:
            r.force_close()
        return r

    def _given_token(self, request) -> tuple[str | None, bool]:
        """(token the request carries, whether it came in the cookie)."""
        given = request.query.get("token") or request.headers.get("X-Steadyframe-Token")
        auth = request.headers.get("Authorization") or ""
        if not given and auth[:7].lower() == "bearer ":
            given = auth[7:].strip()
        if given:
            return given, False
        return request.cookies.get(self._cookie), True

    # ------------------------------------------------------------------ dispatch
    async def _dispatch(self, request: web.BaseRequest) -> web.StreamResponse:
        self.requests += 1
        conn = self._conns.get(request.protocol)
        if conn is not None:
            conn.served = True
        try:
            return await self._route(request, conn)
        except BadRequest as exc:
            return self._json(exc.status, {"error": str(exc)}, close=exc.status in (408, 413))
        except Busy:
            return self._json(503, {"error": "server busy, try again"})
        except asyncio.CancelledError:
            raise
        except ConnectionError:
            return web.Response(status=499)  # the client went away; nothing will be sent
        except Exception:
            log.exception("operator server: request %s %s failed", request.method, request.path)
            return self._json(500, {"error": "internal error (logged)"})

    async def _route(self, request: web.BaseRequest, conn: _Conn | None) -> web.StreamResponse:
        if conn is not None and conn.over:
            self.refused += 1
            return self._json(503, {"error": f"too many connections (limit {self.max_connections})"}, close=True)
        host = request.headers.get("Host")
        if not host_allowed(host, self._names):
            self.denied += 1
            return self._json(403, {"error": "Host header not allowed (use the address the server printed)"},
                              close=True)
        path, method = request.path, request.method
        if path == "/favicon.ico":  # browsers ask without the page's query string
            return web.Response(status=204, headers=_SECURITY_HEADERS)
        set_cookie = False
        if self.token is not None:
            given, from_cookie = self._given_token(request)
            if not token_matches(given, self.token):
                self.denied += 1
                return self._json(401, {"error": "access token required: open the address with ?token=... "
                                                 "that steadyframe live printed"})
            set_cookie = not from_cookie
        if method not in ("GET", "HEAD") or path == "/ws":  # state-changing, or a WebSocket
            if not origin_allowed(request.headers.get("Origin"), host, request.headers.get("Sec-Fetch-Site")):
                self.denied += 1
                return self._json(403, {"error": "cross-origin request refused"})
        route = _ROUTES.get(path)
        if route is None:
            return self._json(404, {"error": f"no such page: {path[:100]}"})
        methods, name = route
        if method not in methods:
            r = self._json(405, {"error": f"{method} not allowed on {path}"})
            r.headers["Allow"] = ", ".join(methods)
            return r
        resp = await getattr(self, name)(request, path)
        if set_cookie and name == "_page_route":
            resp.set_cookie(self._cookie, self.token, httponly=True, samesite="Strict", path="/")
        return resp

    # ------------------------------------------------------------------ routes
    async def _page_route(self, request, path) -> web.StreamResponse:
        return web.Response(body=self._page, content_type="text/html", charset="utf-8",
                            headers=_SECURITY_HEADERS)

    async def _stats_route(self, request, path) -> web.StreamResponse:
        return self._json(200, await self._workers.call(self.live.stats))

    async def _channels_route(self, request, path) -> web.StreamResponse:
        current = self.session.stabilizer.channel if hasattr(self.session.stabilizer, "channel") else None
        return self._json(200, {"channels": [{"name": n, "available": m is None, "missing": m}
                                             for n, m in self._channels.items()], "current": current})

    async def _snapshot_route(self, request, path) -> web.StreamResponse:
        feed = self.session.hub[path.rsplit("/", 1)[1].split(".")[0]]
        latest = await self._workers.call(feed.latest)
        if latest is None:
            return self._json(503, {"error": "no frame yet"})
        return web.Response(body=latest[1], content_type="image/jpeg", headers=_SECURITY_HEADERS)

    async def _stream_route(self, request, path) -> web.StreamResponse:
        pump = self._pumps[path.rsplit("/", 1)[1].split(".")[0]]
        feed = pump.feed
        resp = web.StreamResponse(status=200, headers={
            **_SECURITY_HEADERS, "Content-Type": f"multipart/x-mixed-replace; boundary={BOUNDARY}",
            "Cache-Control": "no-store, no-cache, must-revalidate", "Pragma": "no-cache"})
        resp.force_close()
        if request.method == "HEAD":
            return resp
        sock = request.transport.get_extra_info("socket") if request.transport is not None else None
        if sock is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, STREAM_SNDBUF)
            except OSError:
                pass
        with feed.cv:
            feed.requests += 1
            feed.viewers += 1
        pump.add_viewer()
        try:
            await resp.prepare(request)
            head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: ".encode()
            seq = 0
            while not self._closing:
                got = await pump.newer(seq, 1.0)
                transport = request.transport
                if transport is None or transport.is_closing():
                    break
                if got is None:
                    if pump.ended:
                        break
                    continue
                seq, jpeg = got
                if transport.get_write_buffer_size() > 0:  # this viewer is behind: skip the frame
                    continue
                await resp.write(head + str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
                with feed.cv:
                    feed.frames_sent += 1
        except ConnectionError:
            pass
        finally:
            pump.remove_viewer()
            with feed.cv:
                feed.viewers -= 1
        return resp

    async def _ws_route(self, request, path) -> web.StreamResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096, compress=False)
        if not ws.can_prepare(request).ok:
            return self._json(400, {"error": "expected a WebSocket handshake"})
        await ws.prepare(request)
        self.ws_opened += 1
        self._ws[ws] = request.transport
        try:
            await ws.send_str(await self._workers.call(self._stats_text))
            async for _msg in ws:  # the page sends nothing; whatever arrives is ignored
                pass
        except (ConnectionError, Busy):
            pass
        finally:
            self._ws.pop(ws, None)
        return ws

    async def _settings_route(self, request, path) -> web.StreamResponse:
        n = request.content_length
        if n is not None and n > MAX_BODY:
            raise BadRequest(413, f"request body over {MAX_BODY} bytes")
        try:
            body = await asyncio.wait_for(self._read_body(request), self.request_timeout)
        except asyncio.TimeoutError:
            raise BadRequest(408, f"request body not received within {self.request_timeout:g} s") from None
        from ..features import CHANNELS

        settings = parse_settings(body, request.headers.get("Content-Type"), CHANNELS.names())
        if self._settings_waiting >= 8:
            raise Busy()
        self._settings_waiting += 1
        try:
            async with self._settings_lock:
                try:
                    new = await self._workers.call(lambda: self.session.apply(**settings))
                except SteadyframeError as exc:  # a bad value, or a channel that cannot be built here
                    raise BadRequest(400, str(exc)) from None
        finally:
            self._settings_waiting -= 1
        log.info("settings changed from %s: %s", request.remote, new)
        return self._json(200, new)

    @staticmethod
    async def _read_body(request) -> bytes:
        chunks, n = [], 0
        while True:
            chunk = await request.content.read(MAX_BODY + 1 - n)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)
            n += len(chunk)
            if n > MAX_BODY:
                raise BadRequest(413, f"request body over {MAX_BODY} bytes")


_GET = ("GET", "HEAD")
_ROUTES = {
    "/": (_GET, "_page_route"),
    "/index.html": (_GET, "_page_route"),
    "/api/stats": (_GET, "_stats_route"),
    "/api/channels": (_GET, "_channels_route"),
    "/ws": (("GET",), "_ws_route"),
    "/stream/raw.mjpg": (_GET, "_stream_route"),
    "/stream/stabilized.mjpg": (_GET, "_stream_route"),
    "/snapshot/raw.jpg": (_GET, "_snapshot_route"),
    "/snapshot/stabilized.jpg": (_GET, "_snapshot_route"),
    "/api/settings": (("POST",), "_settings_route"),
}
