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
    for no_token in (None, False):
        with pytest.raises(OptionError, match="token"):
            LiveServer(s, "0.0.0.0", 0, token=no_token)  # refused before anything is bound
    for bad in ("", "has space", "a/b", "x" * 300, "caf\u00e9"):
        with pytest.raises(OptionError, match="token"):
            LiveServer(s, "127.0.0.1", 0, token=bad)


def test_a_random_token_by_default_printed_in_the_url():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(frames, FPS))
    a, b = LiveServer(s, "127.0.0.1", 0), LiveServer(s, "127.0.0.1", 0)
    try:
        assert a.token and b.token and a.token != b.token and len(a.token) >= 16
        assert a.url == f"http://127.0.0.1:{a.port}/?token={a.token}"
        c = LiveServer(s, "127.0.0.1", 0, token=None)  # no token: loopback only
        assert c.token is None and c.url == f"http://127.0.0.1:{c.port}/"
        c.close()
    finally:
        a.close()
        b.close()


def test_token_is_required_on_every_request(served):
    s, srv, base = served
    for path in ("/", "/api/stats", "/stream/raw.mjpg", "/snapshot/raw.jpg"):
        assert get(base + path)[0] == 401
        assert get(base + path + "?token=wrong")[0] == 401
    assert post_json(base + "/api/settings", {"channel": "orb"})[0] == 401
    assert get(base + "/?token=s3cret")[0] == 200
    assert get(base + "/api/stats", headers={"X-Steadyframe-Token": "s3cret"})[0] == 200
    assert get(base + "/api/stats", headers={"Authorization": "Bearer s3cret"})[0] == 200
    assert get(base + "/api/stats", headers={"Authorization": "Bearer wrong"})[0] == 401
    assert s.stabilizer.channel == "klt"


def test_first_load_sets_a_strict_httponly_cookie_that_replaces_the_token(served):
    s, srv, base = served
    status, body, hdr = get(base + "/?token=s3cret")
    cookie = hdr["Set-Cookie"]
    name, value = cookie.split(";")[0].split("=", 1)
    assert status == 200 and value == "s3cret" and name == f"steadyframe_token_{srv.port}"
    attrs = {a.strip().lower() for a in cookie.split(";")[1:]}
    assert "httponly" in attrs and "samesite=strict" in attrs and "path=/" in attrs
    jar = {"Cookie": f"{name}={value}"}
    assert get(base + "/", headers=jar)[0] == 200  # no token in the URL after the first load
    assert get(base + "/api/stats", headers=jar)[0] == 200
    assert get(base + "/api/stats", headers={"Cookie": f"{name}=wrong"})[0] == 401
    assert get(base + "/api/stats", headers={"Cookie": f"steadyframe_token_1=s3cret"})[0] == 401  # other port's
    assert post_json(base + "/api/settings", {"strength": 7}, headers=jar)[0] == 200
    assert s.stabilizer.stats()["strength"] == 7


def test_host_allowlist_and_origin_check(served):
    """DNS rebinding (a foreign Host) and cross-origin writes are refused; the page's own requests pass."""
    s, srv, base = served
    tok = {"X-Steadyframe-Token": "s3cret"}
    for host in ("evil.example", "evil.example:%d" % srv.port, "127.0.0.1.evil.example", "", "a b", "x@127.0.0.1"):
        assert get(base + "/api/stats", headers={**tok, "Host": host})[0] in (400, 403), host
    for host in (f"127.0.0.1:{srv.port}", f"localhost:{srv.port}", "127.0.0.1"):
        assert get(base + "/api/stats", headers={**tok, "Host": host})[0] == 200, host
    own = f"http://127.0.0.1:{srv.port}"
    for origin in ("http://evil.example", "null", f"http://localhost:{srv.port}", f"https://127.0.0.1:{srv.port}x",
                   f"{own}/path"):
        assert post_json(base + "/api/settings", {"strength": 3}, headers={**tok, "Origin": origin})[0] == 403
    assert post_json(base + "/api/settings", {"strength": 3}, headers={**tok, "Sec-Fetch-Site": "cross-site"})[0] == 403
    assert s.stabilizer.stats()["strength"] != 3  # none of them changed anything
    assert post_json(base + "/api/settings", {"strength": 4}, headers={**tok, "Origin": own})[0] == 200
    assert post_json(base + "/api/settings", {"strength": 5}, headers={**tok, "Sec-Fetch-Site": "same-origin"})[0] == 200
    assert s.stabilizer.stats()["strength"] == 5


def test_page_stats_snapshot_and_settings(served):
    s, srv, base = served
    status, body, hdr = get(base + "/?token=s3cret")
    assert status == 200 and b"stabilized" in body.lower() and hdr["Content-Type"].startswith("text/html")
    assert b"new WebSocket(" in body and b"setInterval" not in body and b"/api/stats" not in body  # no polling
    assert b"frame-ancestors 'none'" in hdr["Content-Security-Policy"].encode() and hdr["X-Frame-Options"] == "DENY"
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
    assert post_json(base + "/api/settings?token=s3cret", {"strength": 1e300})[0] == 400
    assert post_json(base + "/api/settings?token=s3cret", {"strength": True})[0] == 400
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


def test_a_channel_whose_libraries_are_missing_is_a_4xx_and_the_session_goes_on(served):
    from steadyframe.live._channels import channel_availability

    missing = [n for n, why in channel_availability().items() if why is not None]
    if not missing:
        pytest.skip("every channel's libraries are installed here")
    s, srv, base = served
    tok = {"X-Steadyframe-Token": "s3cret"}
    status, page, _ = get(base + "/", headers=tok)
    for name in missing:  # the page shows it, disabled
        assert f'id="btn-{name}" disabled'.encode() in page
        status, doc = post_json(base + "/api/settings", {"channel": name}, headers=tok)
        assert status == 400 and doc["error"], doc
    n = s.frames_processed
    deadline = time.monotonic() + 10
    while s.frames_processed < n + 10 and time.monotonic() < deadline:
        time.sleep(0.05)
    st = get_json(base + "/api/stats", headers=tok)[1]
    assert st["running"] and st["error"] is None and st["frames_processed"] >= n + 10
    assert st["channel"] == "klt"


def test_page_buttons_come_from_the_channel_registry(served):
    from steadyframe.features import CHANNELS

    s, srv, base = served
    page = get(base + "/?token=s3cret")[1].decode()
    for name in CHANNELS.names():
        assert f'data-channel="{name}"' in page
    doc = get_json(base + "/api/channels?token=s3cret")[1]
    assert [c["name"] for c in doc["channels"]] == CHANNELS.names()
    assert all(c["available"] for c in doc["channels"] if c["name"] in ("klt", "orb"))
    assert doc["current"] == "klt"


def test_allowed_hosts_add_names_to_the_host_allowlist():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(frames, FPS))
    srv = LiveServer(s, "127.0.0.1", 0, token=None, allowed_hosts=["Robot.Local"]).start()
    base = f"http://127.0.0.1:{srv.port}"
    try:
        assert get(base + "/favicon.ico", headers={"Host": f"robot.local:{srv.port}"})[0] == 204
        assert get(base + "/", headers={"Host": f"robot.local:{srv.port}"})[0] == 200  # no token: loopback only
        assert get(base + "/", headers={"Host": f"robot.local.evil.example:{srv.port}"})[0] == 403
        assert get(base + "/", headers={"Host": "other.local"})[0] == 403
    finally:
        srv.close()
