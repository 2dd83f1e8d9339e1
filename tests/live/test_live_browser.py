"""Headless Chromium loads the operator page: both streams render, a switch takes effect, a screenshot."""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import tempfile
import time

import numpy as np
import pytest

from steadyframe.live import LiveServer, LiveSession, SimulatedCamera

from live_helpers import FPS, get_json, shaky

CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium") or "", shutil.which("chromium-browser") or "")
                 if p and os.path.exists(p)), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed "
                                "(Debian: apt-get install -y chromium; .ci/run installs it)")


def _chromium(url: str, shot, timeout: float = 60.0) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="sf-chromium-") as profile:
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--window-size=1280,760",
               "--hide-scrollbars", "--virtual-time-budget=3000", f"--screenshot={shot}", url]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_page_renders_both_streams_and_switches_channel(tmp_path):
    import cv2

    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(lambda: itertools.cycle(frames), FPS), latency_frames=2).start()
    srv = LiveServer(s, "127.0.0.1", 0, token="tok3n").start()
    base = f"http://127.0.0.1:{srv.port}"
    try:
        deadline = time.monotonic() + 5
        while s.frames_processed < 5 and time.monotonic() < deadline:
            time.sleep(0.05)
        shot = tmp_path / "operator-page.png"
        # ?autoswitch=orb makes the page press its ORB button (the button's own click handler)
        t0 = time.monotonic()
        r = _chromium(f"{base}/?token=tok3n&autoswitch=orb", shot)
        took = time.monotonic() - t0
        assert r.returncode == 0, r.stderr[-2000:]
        st = get_json(f"{base}/api/stats?token=tok3n")[1]
    finally:
        srv.close()
        s.close()
    print(f"chromium took {took:.1f} s; streams {st['streams']}; screenshot {shot}")
    # both MJPEG streams were requested by the page and frames were sent on each
    for name in ("raw", "stabilized"):
        assert st["streams"][name]["requests"] >= 1, st["streams"]
        assert st["streams"][name]["frames_sent"] >= 2, st["streams"]
    # the switch took effect on the live pipeline
    assert st["channel"] == "orb" and st["rebuilds"] >= 1
    # only the first load carried the token (in its URL); the streams, the WebSocket and the switch were
    # authorized by the cookie it set, and the page's figures came over the WebSocket, not by polling
    assert st["http_denied"] == 0
    assert st["ws_opened"] >= 1
    # the screenshot shows the page with pictures in it, not a blank page
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[1] == 1280
    assert float(img.std()) > 20
    h, w = img.shape[:2]
    left, right = img[110:400, 40:600], img[110:400, 680:1240]  # the two video panels
    for panel in (left, right):
        assert float(panel.std()) > 25 and len(np.unique(panel.reshape(-1, 3), axis=0)) > 500
