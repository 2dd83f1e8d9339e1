"""Bad sources give a clear one-line error or a reconnect, never a hang or a crash."""

from __future__ import annotations

import os
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from steadyframe.live import LiveCapture, LiveSession, SimulatedCamera
from steadyframe.types import InputError

from live_helpers import FPS, shaky


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Bad(BaseHTTPRequestHandler):
    mode = "garbage"

    def log_message(self, *a):
        pass

    def do_GET(self):
        if self.mode == "stall":  # accept, then never answer
            self.server.stalled.wait(30)
            return
        body = np.random.default_rng(0).integers(0, 256, 200_000, dtype=np.uint8).tobytes()
        self.send_response(200)
        self.send_header("Content-Type", "video/mp4")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


@pytest.fixture
def bad_server():
    servers = []

    def make(mode):
        h = type("H", (_Bad,), {"mode": mode})
        srv = ThreadingHTTPServer(("127.0.0.1", 0), h)
        srv.daemon_threads = True
        srv.stalled = threading.Event()
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return f"http://127.0.0.1:{srv.server_address[1]}/stream"

    yield make
    for srv in servers:
        srv.stalled.set()
        srv.shutdown()
        srv.server_close()


def _fails_fast(src, limit: float, **kw) -> str:
    t0 = time.monotonic()
    with pytest.raises(InputError) as ei:
        LiveCapture(src, **kw).start()
    took = time.monotonic() - t0
    msg = str(ei.value)
    assert "\n" not in msg and took < limit, (msg, took)
    return msg


def test_unreachable_url():
    msg = _fails_fast(f"http://127.0.0.1:{_free_port()}/cam.mjpg", 8.0, open_timeout=5)
    assert "127.0.0.1" in msg


def test_unplugged_camera():
    assert "camera 57" in _fails_fast(57, 8.0)
    assert "/dev/video57" in _fails_fast("/dev/video57", 8.0)


def test_garbage_stream(bad_server):
    url = bad_server("garbage")
    assert url in _fails_fast(url, 10.0, open_timeout=8)


def test_stalling_url_times_out_opening(bad_server):
    url = bad_server("stall")
    msg = _fails_fast(url, 5.0, open_timeout=1.5)
    assert "timed out" in msg


def test_missing_file_and_folder(tmp_path):
    assert "no such file" in _fails_fast(str(tmp_path / "nope.mp4"), 3.0)
    (tmp_path / "junk.mp4").write_bytes(b"\x00garbage" * 1000)
    assert "junk.mp4" in _fails_fast(str(tmp_path / "junk.mp4"), 3.0)
    os.mkdir(tmp_path / "empty")
    assert "no image files" in _fails_fast(str(tmp_path / "empty"), 3.0)


def test_stall_mid_stream_reconnects_with_backoff():
    _, frames, _ = shaky(160)
    release = threading.Event()
    opened = []

    def camera():  # 15 frames, then the camera hangs (a stalled driver); later it hangs at once
        opened.append(time.monotonic())
        if len(opened) == 1:
            yield from frames[:15]
        release.wait(20)

    cap = LiveCapture(SimulatedCamera(camera, FPS), read_timeout=0.4, backoff=(0.2, 1.0), max_reconnects=3)
    with LiveSession(cap, latency_frames=1) as s:
        assert s.wait(15), "a stalled source must not hang the session"
    release.set()
    st = s.stats()
    assert st["state"] == "failed" and "stalled" in (st["last_error"] or "")
    assert st["reconnects"] == 3 and len(opened) == 4
    gaps = np.diff(opened)
    assert gaps[2] > gaps[1] + 0.2  # the pause doubles between attempts (0.2, 0.4, 0.8 s, plus the read timeout)
    assert s.frames_processed >= 10


def test_source_dropping_out_reconnects_and_resumes():
    _, frames, _ = shaky(160)
    calls = []

    def camera():
        calls.append(1)
        if len(calls) == 2:
            raise OSError("device unplugged")  # the second attempt fails, the third works
        yield from frames[:20]

    cap = LiveCapture(SimulatedCamera(camera, FPS), backoff=(0.1, 0.5), max_reconnects=5)
    with LiveSession(cap, latency_frames=1) as s:
        deadline = time.monotonic() + 10
        while len(calls) < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert s.running
    assert s.frames_processed >= 40 and s.stats()["reconnects"] >= 2
