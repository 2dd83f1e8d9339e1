"""``steadyframe live`` on the command line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest

from steadyframe.cli import main

from live_helpers import shaky


@pytest.fixture(scope="module")
def clip_file(tmp_path_factory):
    from steadyframe.bench.synth import write_clip

    clip, _, _ = shaky(45, seed=9)
    return write_clip(clip, tmp_path_factory.mktemp("liveclip"))["shaky"]


def test_live_file_with_record_and_json(clip_file, tmp_path, capsys):
    out = tmp_path / "steady.mp4"
    rc = main(["live", "--source", str(clip_file), "--latency-frames", "2", "--record", str(out), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["state"] == "ended" and doc["frames_processed"] == doc["frames_recorded"] > 40
    assert doc["latency_frames"] == 2 and out.exists()


def test_no_token_only_on_loopback_and_bad_tokens_refused(clip_file, capsys):
    for argv in (["--serve", "0.0.0.0:0", "--no-token"], ["--serve", "[::]:0", "--no-token"],
                 ["--serve", "127.0.0.1:0", "--token", "two words"], ["--serve", "127.0.0.1:0", "--token", ""]):
        assert main(["live", "--source", str(clip_file), *argv]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "token" in err and err.startswith("steadyframe: error:"), err


@pytest.mark.parametrize("src", ["57", "/dev/video57", "http://127.0.0.1:9/none.mjpg", "/no/such/file.mp4"])
def test_bad_sources_one_line_error(src, capsys):
    assert main(["live", "--source", src, "--open-timeout", "3"]) == 1
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("steadyframe:")]
    assert len(err) == 1 and err[0].startswith("steadyframe: error:")


def test_bad_record_path_and_options(clip_file, tmp_path, capsys):
    assert main(["live", "--source", str(clip_file), "--record", str(tmp_path / "x" / "y.mp4")]) == 1
    assert main(["live", "--source", str(clip_file), "--record", str(tmp_path / "y.txt")]) == 1
    assert main(["live", "--source", str(clip_file), "--latency-frames", "-1"]) == 2


def test_serve_on_loopback_subprocess(clip_file):
    """The real program: --serve with a port, the page answers, SIGTERM ends it cleanly."""
    import urllib.request

    from live_helpers import get_json

    with __import__("socket").socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.Popen([sys.executable, "-m", "steadyframe", "live", "--source", str(clip_file), "--loop",
                          "--serve", f"127.0.0.1:{port}", "--quiet"], stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        # a random token, printed in the URL even on loopback
        m = re.search(rf"http://127\.0\.0\.1:{port}/\?token=([A-Za-z0-9_-]{{16,}})\s*$", line)
        assert m, line
        token = m.group(1)
        assert get_json(f"http://127.0.0.1:{port}/api/stats")[0] == 401
        deadline = time.monotonic() + 10
        st = {}
        while time.monotonic() < deadline:
            st = get_json(f"http://127.0.0.1:{port}/api/stats?token={token}")[1]
            if st["frames_processed"] > 5:
                break
            time.sleep(0.1)
        assert st["frames_processed"] > 5 and st["running"]
        assert urllib.request.urlopen(f"http://127.0.0.1:{port}/?token={token}", timeout=5).status == 200
        p.terminate()
        assert p.wait(10) == 0
    finally:
        if p.poll() is None:
            p.kill()
