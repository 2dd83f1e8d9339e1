"""Load on loopback: viewers come and go; the pipeline keeps its rate and never stops."""

from __future__ import annotations

import socket
import threading
import itertools
import time

from steadyframe.live import LiveServer, LiveSession, SimulatedCamera

from live_helpers import FPS, get_json, shaky


def _rate(session, seconds: float) -> float:
    n0, t0 = session.frames_processed, time.monotonic()
    time.sleep(seconds)
    return (session.frames_processed - n0) / (time.monotonic() - t0)


def _viewer(port: int, path: str, stop: threading.Event, counts: dict, lock: threading.Lock, k: int) -> None:
    """Connect, read a few frames (or stop reading abruptly), disconnect, repeat."""
    while not stop.is_set():
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=5) as c:
                c.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
                got, want = 0, 3 + k % 5
                buf = b""
                while got < want and not stop.is_set():
                    data = c.recv(65536)
                    if not data:
                        break
                    buf += data
                    got = buf.count(b"\xff\xd8")
                with lock:
                    counts["sessions"] += 1
                    counts["frames"] += got
                if k % 3 == 0:  # some viewers hang around without reading for a moment
                    time.sleep(0.3)
        except OSError:
            with lock:
                counts["errors"] += 1
        time.sleep(0.05)


def test_viewers_connecting_and_leaving_do_not_slow_or_stop_the_pipeline():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(lambda: itertools.cycle(frames), FPS), latency_frames=2).start()
    srv = LiveServer(s, "127.0.0.1", 0, token=None).start()
    try:
        time.sleep(0.5)
        base_rate = _rate(s, 1.5)
        stop, lock = threading.Event(), threading.Lock()
        counts = {"sessions": 0, "frames": 0, "errors": 0}
        paths = ["/stream/raw.mjpg", "/stream/stabilized.mjpg"]
        viewers = [threading.Thread(target=_viewer, args=(srv.port, paths[k % 2], stop, counts, lock, k), daemon=True)
                   for k in range(8)]
        for v in viewers:
            v.start()
        loaded_rate = _rate(s, 3.0)
        stop.set()
        for v in viewers:
            v.join(5)
        after_rate = _rate(s, 1.0)  # every viewer has left: still running
        st = get_json(f"http://127.0.0.1:{srv.port}/api/stats")[1]
    finally:
        srv.close()
        s.close()
    print(f"processed fps: {base_rate:.1f} without viewers, {loaded_rate:.1f} with 8 viewers, "
          f"{after_rate:.1f} after; {counts}")
    assert base_rate > 0.8 * FPS
    assert loaded_rate >= 0.8 * base_rate, (base_rate, loaded_rate)
    assert after_rate >= 0.8 * base_rate, (base_rate, after_rate)
    assert counts["sessions"] >= 16 and counts["frames"] > 50
    assert st["running"] and st["streams"]["raw"]["requests"] >= 8 and st["streams"]["stabilized"]["requests"] >= 8
