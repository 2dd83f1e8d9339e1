"""The operator server on loopback: page, streams, stats, controls, token, bind refusal."""

from __future__ import annotations

import itertools
import time

import pytest

from steadyframe.live import LiveServer, LiveSession, SimulatedCamera, is_loopback, parse_serve
from steadyframe.types import OptionError

from live_helpers import FPS, get, get_json, post_json, shaky


@pytest.fixture
def served():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(lambda: itertools.cycle(frames), FPS), latency_frames=2).start()
    srv = LiveServer(s, "127.0.0.1", 0, token="s3cret").start()
    yield s, srv, f"http://127.0.0.1:{srv.port}"
    srv.close()
    s.close()


def test_parse_serve_and_loopback():
    assert parse_serve("") == ("127.0.0.1", 8080)
    assert parse_serve(None) == ("127.0.0.1", 8080)
    assert parse_serve("9000") == ("127.0.0.1", 9000)
    assert parse_serve(":9000") == ("127.0.0.1", 9000)
    assert parse_serve("0.0.0.0:81") == ("0.0.0.0", 81)
    assert parse_serve("[::1]:82") == ("::1", 82)
    with pytest.raises(OptionError):
        parse_serve("host:port")
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")


def test_non_loopback_needs_a_token():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(frames, FPS))
    with pytest.raises(OptionError, match="token"):
        LiveServer(s, "0.0.0.0", 0)


def test_token_is_required_on_every_request(served):
    s, srv, base = served
    for path in ("/", "/api/stats", "/stream/raw.mjpg", "/snapshot/raw.jpg"):
        assert get(base + path)[0] == 401
        assert get(base + path + "?token=wrong")[0] == 401
    assert post_json(base + "/api/settings", {"channel": "orb"})[0] == 401
    assert get(base + "/?token=s3cret")[0] == 200
    assert get(base + "/api/stats", headers={"X-Steadyframe-Token": "s3cret"})[0] == 200
    assert get(base + "/api/stats", headers={"Authorization": "Bearer s3cret"})[0] == 200
    assert s.stabilizer.channel == "klt"


def test_page_stats_snapshot_and_settings(served):
    s, srv, base = served
    status, body, hdr = get(base + "/?token=s3cret")
    assert status == 200 and b"stabilized" in body.lower() and hdr["Content-Type"].startswith("text/html")
    deadline = time.monotonic() + 5
    while s.frames_processed < 10 and time.monotonic() < deadline:
        time.sleep(0.05)
    status, st = get_json(base + "/api/stats?token=s3cret")
    for key in ("fps_in", "fps_out", "capture_fps", "latency_ms_mean", "inliers", "motion_intensity", "channel",
                "strength", "dropped", "reconnects", "frames_processed", "streams"):
        assert key in st
    status, jpg, hdr = get(base + "/snapshot/stabilized.jpg?token=s3cret")
    assert status == 200 and jpg[:2] == b"\xff\xd8"
    status, new = post_json(base + "/api/settings?token=s3cret", {"channel": "orb", "strength": 6})
    assert status == 200 and new["channel"] == "orb" and new["strength"] == 6
    n = s.frames_processed
    deadline = time.monotonic() + 5
    while s.frames_processed < n + 10 and time.monotonic() < deadline:
        time.sleep(0.05)
    st = get_json(base + "/api/stats?token=s3cret")[1]
    assert st["channel"] == "orb" and st["strength"] == 6 and st["frames_processed"] >= n + 10
    assert post_json(base + "/api/settings?token=s3cret", {"channel": "nope"})[0] == 400
    assert post_json(base + "/api/settings?token=s3cret", {"strength": "x"})[0] == 400
    assert post_json(base + "/api/settings?token=s3cret", {"zoom": 2})[0] == 400
    assert get(base + "/nothing?token=s3cret")[0] == 404
    assert s.stabilizer.channel == "orb"


def test_mjpeg_stream_sends_jpeg_parts(served):
    import urllib.request

    s, srv, base = served
    with urllib.request.urlopen(base + "/stream/stabilized.mjpg?token=s3cret", timeout=5) as r:
        assert r.headers["Content-Type"].startswith("multipart/x-mixed-replace")
        data = b""
        while data.count(b"\xff\xd8") < 3:
            data += r.read1(65536)
    assert data.startswith(b"--steadyframe-frame")
    assert get_json(base + "/api/stats?token=s3cret")[1]["streams"]["stabilized"]["requests"] >= 1
