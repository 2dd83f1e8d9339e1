"""Load and abuse on loopback: viewers, stalled and slow clients, a settings burst, a connection flood.

Bounded in count and time (a few seconds).  It checks behaviour, not speed:
the pipeline keeps producing frames, every request is answered, stalled and
slow clients are dropped within the server's timeouts (with generous
slack), a foreign page changes nothing, and the thread count returns to
what it was before the load.
"""

from __future__ import annotations

import itertools
import json
import random
import socket
import struct
import threading
import time

from steadyframe.live import LiveServer, LiveSession, SimulatedCamera

from live_helpers import FPS, raw_http, shaky

TIMEOUTS = dict(request_timeout=1.0, keepalive_timeout=1.5, write_timeout=1.0)
SLACK = 6.0  # seconds on top of a timeout before "dropped within the timeout" fails


def _session():
    _, frames, _ = shaky(160)
    return LiveSession(SimulatedCamera(lambda: itertools.cycle(frames), FPS), latency_frames=2).start()


def _rss_mb() -> float | None:
    """Resident memory of this process in MB (Linux), else None."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _wait(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return cond()


def _closed_by_server(c: socket.socket, within: float) -> float | None:
    """Read (and discard) until the server closes; seconds it took, or None if still open after ``within``."""
    t0 = time.monotonic()
    c.settimeout(0.2)
    while time.monotonic() - t0 < within:
        try:
            if not c.recv(1 << 20):
                return time.monotonic() - t0
        except socket.timeout:
            continue
        except OSError:  # reset by the server
            return time.monotonic() - t0
    return None


def _viewer(port, token, path, stop, counts, lock, k):
    """Connect, read a few frames, leave (politely, or abruptly with a reset), repeat."""
    while not stop.is_set():
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=5) as c:
                c.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Steadyframe-Token: {token}\r\n\r\n"
                          .encode())
                got, want, buf = 0, 2 + k % 4, b""
                while got < want and not stop.is_set():
                    data = c.recv(65536)
                    if not data:
                        break
                    buf += data
                    got = buf.count(b"\xff\xd8")
                if not buf.startswith(b"HTTP/1.1 200"):
                    raise AssertionError(buf[:100])
                if k % 2:  # abrupt: RST instead of FIN
                    c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                with lock:
                    counts["viewer_sessions"] += 1
                    counts["frames"] += got
        except OSError:
            with lock:
                counts["viewer_errors"] += 1
        time.sleep(0.02)


def _settings_burst(port, token, n, results, lock, seed):
    rnd = random.Random(seed)
    for _ in range(n):
        cross = rnd.random() < 0.3
        if cross:  # a foreign page: a fixed strength that a legitimate change never sets
            body, extra = b'{"strength": 199}', "Origin: http://evil.example\r\n"
        else:
            doc = rnd.choice([{"strength": rnd.randint(1, 30)}, {"channel": rnd.choice(["klt", "orb"])},
                              {"strength": 1e400}, {"channel": "nope"}, {"strength": -4}])
            body, extra = json.dumps(doc).encode(), ""
        head = (f"POST /api/settings HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Steadyframe-Token: {token}\r\n"
                f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\nConnection: close\r\n{extra}\r\n")
        try:
            status = raw_http(port, head.encode() + body, timeout=20)[0]
        except (AssertionError, OSError) as exc:
            status = f"unanswered: {exc}"
        with lock:
            results.append((cross, status))


def test_load_and_abuse_leave_the_pipeline_running_and_threads_at_baseline():
    s = _session()
    srv = LiveServer(s, "127.0.0.1", 0, max_connections=48, **TIMEOUTS).start()
    port, token = srv.port, srv.token
    sockets: list[socket.socket] = []
    try:
        assert _wait(lambda: s.frames_processed > 5, 10)
        assert raw_http(port, f"GET /api/stats HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Steadyframe-Token: {token}\r\n"
                              f"Connection: close\r\n\r\n".encode())[0] == 200
        baseline = threading.active_count()
        rss0 = _rss_mb()
        stop, lock = threading.Event(), threading.Lock()
        counts = {"viewer_sessions": 0, "frames": 0, "viewer_errors": 0}
        results: list = []
        progress: list[int] = []

        # clients that misbehave: stalled viewers (never read), slowloris (headers one byte at a time),
        # idle connections (send nothing)
        stalled = []
        for k in range(6):
            c = socket.socket()
            c.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            c.connect(("127.0.0.1", port))
            c.sendall(f"GET /stream/{'raw' if k % 2 else 'stabilized'}.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                      f"X-Steadyframe-Token: {token}\r\n\r\n".encode())
            stalled.append(c)
        idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(6)]
        slow = [socket.create_connection(("127.0.0.1", port)) for _ in range(4)]
        sockets += stalled + idle + slow
        slow_text = f"GET /api/stats HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Steadyframe-Token: {token}\r\nX-Pad: ".encode()
        slow_closed: dict[int, float] = {}

        def drip():
            t0 = time.monotonic()
            i = 0
            while len(slow_closed) < len(slow) and time.monotonic() - t0 < TIMEOUTS["request_timeout"] + SLACK:
                for j, c in enumerate(slow):
                    if j in slow_closed:
                        continue
                    try:
                        c.send(slow_text[i:i + 1] if i < len(slow_text) else b"a")
                    except OSError:
                        slow_closed[j] = time.monotonic() - t0
                i += 1
                time.sleep(0.1)

        threads = [threading.Thread(target=drip, daemon=True)]
        threads += [threading.Thread(target=_viewer, daemon=True,
                                     args=(port, token, ("/stream/raw.mjpg", "/stream/stabilized.mjpg")[k % 2],
                                           stop, counts, lock, k)) for k in range(8)]
        threads += [threading.Thread(target=_settings_burst, daemon=True, args=(port, token, 12, results, lock, k))
                    for k in range(4)]
        for t in threads:
            t.start()
        t_load = time.monotonic()
        while time.monotonic() - t_load < 4.0:  # the pipeline keeps producing frames under load
            n0 = s.frames_processed
            time.sleep(0.5)
            progress.append(s.frames_processed - n0)
            assert s.running and s.error is None

        # stalled viewers and idle connections are dropped within the timeouts (with slack)
        for c in stalled:
            assert _closed_by_server(c, SLACK) is not None, "a stalled viewer was never dropped"
        for c in idle:
            assert _closed_by_server(c, SLACK) is not None, "an idle connection was never dropped"
        stop.set()
        for t in threads:
            t.join(30)
        assert not any(t.is_alive() for t in threads)
        assert len(slow_closed) == len(slow), "a slowloris client was never dropped"
        assert max(slow_closed.values()) < TIMEOUTS["request_timeout"] + SLACK

        # a flood of connections beyond the limit: every request is answered, 200 or 503
        flood = [socket.create_connection(("127.0.0.1", port)) for _ in range(60)]
        sockets += flood
        assert _wait(lambda: srv.connections >= 48, 5)
        flood_status = []
        for c in flood:
            c.sendall(f"GET /api/stats HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Steadyframe-Token: {token}\r\n"
                      f"Connection: close\r\n\r\n".encode())
        for c in flood:
            c.settimeout(10)
            buf = b""
            while b"\r\n" not in buf:
                data = c.recv(4096)
                if not data:
                    break
                buf += data
            flood_status.append(int(buf.split()[1]) if buf.startswith(b"HTTP/") else None)
            c.close()

        for c in sockets:
            c.close()
        # everyone has left: the server's connections, viewers and threads return to where they were
        assert _wait(lambda: srv.connections == 0, TIMEOUTS["keepalive_timeout"] + SLACK), srv.connections
        st = srv.stats()
        assert _wait(lambda: threading.active_count() <= baseline, 5), (threading.active_count(), baseline,
                                                                        [t.name for t in threading.enumerate()])
        n0 = s.frames_processed
        assert _wait(lambda: s.frames_processed > n0 + 5, 5)  # and the pipeline still runs
        final = s.stabilizer.stats()["strength"]
        rss1 = _rss_mb()
    finally:
        for c in sockets:
            c.close()
        srv.close()
        s.close()
    print(f"frames per 0.5 s under load: {progress}; viewers {counts}; settings answers "
          f"{sorted(set(str(r[1]) for r in results))}; flood {sorted(set(flood_status), key=str)}; "
          f"slowloris dropped after {sorted(round(v, 1) for v in slow_closed.values())} s; dropped {st['http_dropped']}; "
          f"resident memory {rss0} -> {rss1} MB")
    if rss0 is not None:  # nothing is kept per client: memory stays bounded (generous: no per-connection leak)
        assert rss1 - rss0 < 150, (rss0, rss1)
    assert all(p > 0 for p in progress), progress
    assert counts["viewer_sessions"] >= 8 and counts["frames"] > 16 and counts["viewer_errors"] == 0, counts
    assert st["viewers"] == 0 and st["ws_clients"] == 0
    assert st["http_dropped"] >= len(stalled) + len(idle)
    assert len(results) == 48 and all(isinstance(r[1], int) for r in results), results  # every one answered
    assert all(r[1] == 403 for r in results if r[0])  # foreign pages: refused ...
    assert final != 199  # ... and never took effect
    assert all(r[1] in (200, 400, 503) for r in results if not r[0])
    assert any(r[1] == 200 for r in results if not r[0])
    assert all(code in (200, 503) for code in flood_status), flood_status
    assert 503 in flood_status  # the limit was reached and answered, not ignored


def test_connections_over_the_limit_are_answered_503_and_the_server_recovers():
    s = _session()
    srv = LiveServer(s, "127.0.0.1", 0, token=None, max_connections=4, request_timeout=5.0).start()
    port = srv.port
    held = []
    try:
        held = [socket.create_connection(("127.0.0.1", port)) for _ in range(4)]
        assert _wait(lambda: srv.connections == 4, 5)
        req = f"GET /api/stats HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode()
        for _ in range(3):
            status, _, body = raw_http(port, req)
            assert status == 503 and b"too many connections" in body
        for c in held:
            c.close()
        assert _wait(lambda: srv.connections == 0, 5)
        assert raw_http(port, req)[0] == 200
    finally:
        for c in held:
            c.close()
        srv.close()
        s.close()


def test_websocket_pushes_figures_and_refuses_foreign_pages():
    import asyncio

    import aiohttp

    s = _session()
    srv = LiveServer(s, "127.0.0.1", 0, token="wst0ken", stats_interval=0.2).start()
    base = f"http://127.0.0.1:{srv.port}"

    async def run():
        out = {}
        async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as http:  # IP hosts too
            async with http.get(base + "/?token=wst0ken") as r:  # the first load sets the cookie
                assert r.status == 200
            async with http.ws_connect(base + "/ws", origin=base) as ws:  # the cookie alone authorizes
                msgs = [json.loads((await ws.receive(timeout=5)).data) for _ in range(3)]
                out["frames"] = [m["frames_processed"] for m in msgs]
                out["ws_clients"] = msgs[-1]["ws_clients"]
                out["channel"] = msgs[-1]["channel"]
        async with aiohttp.ClientSession() as anon:
            for headers, want in (({}, 401), ({"Origin": "http://evil.example", "X-Steadyframe-Token": "wst0ken"}, 403)):
                try:
                    async with anon.ws_connect(base + "/ws", headers=headers):
                        out.setdefault("accepted", []).append(headers)
                except aiohttp.WSServerHandshakeError as exc:
                    out.setdefault("refused", []).append(exc.status)
        return out

    try:
        assert _wait(lambda: s.frames_processed > 3, 10)
        out = asyncio.run(run())
        assert _wait(lambda: srv.stats()["ws_clients"] == 0, 5)
    finally:
        srv.close()
        s.close()
    assert out["frames"] == sorted(out["frames"]) and out["frames"][-1] > out["frames"][0], out
    assert out["ws_clients"] == 1 and out["channel"] == "klt"
    assert "accepted" not in out and out["refused"] == [401, 403], out
