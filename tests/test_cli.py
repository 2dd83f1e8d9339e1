"""The command line end to end, and every bad input the issue lists."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pytest

from steadyframe.cli import main
from steadyframe.io import probe


def run(*args):
    return subprocess.run([sys.executable, "-m", "steadyframe", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def one_line_error(proc):
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("steadyframe: error: "), lines[0]
    return lines[0]


def test_stabilize_json_summary(shaky_clip, tmp_path):
    out = tmp_path / "o.mp4"
    p = run("stabilize", shaky_clip["shaky"], out, "--json", "--channel", "orb", "--model", "affine",
            "--smoother", "kalman", "--border", "replicate", "--transforms", tmp_path / "t.jsonl")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["channel"] == "orb"
    assert s["frames"] == s["frames_out"] == probe(shaky_clip["shaky"]).frame_count
    assert s["motion_intensity"] in ("low", "medium", "high")
    assert {"fps", "mean_inliers", "fell_back", "status_counts"} <= set(s)


def test_stabilize_text_summary(shaky_clip, tmp_path, capsys):
    assert main(["stabilize", str(shaky_clip["shaky"]), str(tmp_path / "o.mp4"), "-q"]) == 0
    text = capsys.readouterr().out
    assert "stabilized" in text and "fallbacks" in text and "intensity" in text


def test_missing_file(tmp_path):
    line = one_line_error(run("stabilize", tmp_path / "nope.mp4", tmp_path / "o.mp4"))
    assert "nope.mp4" in line


def test_text_file_renamed_mp4(tmp_path):
    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video\n" * 50)
    line = one_line_error(run("stabilize", bad, tmp_path / "o.mp4"))
    assert "notes.mp4" in line


def test_zero_frame_video(tmp_path):
    empty = tmp_path / "empty.mp4"
    with av.open(str(empty), "w") as c:
        s = c.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
    line = one_line_error(run("stabilize", empty, tmp_path / "o.mp4"))
    assert "frame" in line


def test_truncated_file_decodes_what_it_can(shaky_clip_lossless, tmp_path):
    whole = shaky_clip_lossless["shaky"].read_bytes()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(whole[: len(whole) // 2])
    out = tmp_path / "o.mp4"
    p = run("stabilize", cut, out, "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    n_whole = probe(shaky_clip_lossless["shaky"]).frame_count
    assert 0 < s["frames"] < n_whole
    assert s["frames_out"] == s["frames"]
    assert s.get("decode_errors"), s
    assert probe(out).frame_count == s["frames"]


@pytest.mark.parametrize("args", [
    ["--channel", "nope"],
    ["--smoother", "wobbly"],
    ["--border", "pink"],
    ["--strength", "-3"],
    ["--max-zoom", "100"],
    ["--scale", "7"],
    ["--ratio", "5"],
    ["--codec", "divx"],
])
def test_unknown_or_absurd_options(shaky_clip, tmp_path, args):
    one_line_error(run("stabilize", shaky_clip["shaky"], tmp_path / "o.mp4", *args))
    assert not (tmp_path / "o.mp4").exists()


def test_unwritable_output_path(shaky_clip, tmp_path):
    line = one_line_error(run("stabilize", shaky_clip["shaky"], tmp_path / "no" / "such" / "dir" / "o.mp4"))
    assert "dir" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_read_only_directory(shaky_clip, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        one_line_error(run("stabilize", shaky_clip["shaky"], ro / "o.mp4"))
    finally:
        ro.chmod(0o700)


def test_output_equal_to_input(shaky_clip, tmp_path):
    copy = tmp_path / "in.mp4"
    shutil.copy(shaky_clip["shaky"], copy)
    before = copy.read_bytes()
    line = one_line_error(run("stabilize", copy, copy))
    assert "input" in line
    assert copy.read_bytes() == before


def test_failed_run_never_clobbers_existing_output(tmp_path):
    out = tmp_path / "o.mp4"
    out.write_bytes(b"precious")
    bad = tmp_path / "bad.mp4"
    bad.write_text("garbage")
    one_line_error(run("stabilize", bad, out))
    assert out.read_bytes() == b"precious"
    assert {p.name for p in tmp_path.iterdir()} == {"bad.mp4", "o.mp4"}


def test_interrupted_render_keeps_existing_output(shaky_clip, tmp_path, monkeypatch):
    """An exception in the middle of writing leaves the old file and no temporary."""
    import steadyframe.render as pl
    from steadyframe.api import stabilize

    out = tmp_path / "o.mp4"
    out.write_bytes(b"precious")
    real = pl.warp_frame
    calls = {"n": 0}

    def failing(*a, **k):
        calls["n"] += 1
        if calls["n"] > 10:
            raise RuntimeError("disk on fire")
        return real(*a, **k)

    import steadyframe.warp as wp

    monkeypatch.setattr(pl, "warp_frame", failing)  # the BGR path
    monkeypatch.setattr(wp, "warp_frame", failing)  # the I420 path (warp_i420's planes)
    with pytest.raises(RuntimeError):
        stabilize(shaky_clip["shaky"], out)
    assert out.read_bytes() == b"precious"
    assert {p.name for p in tmp_path.iterdir()} == {"o.mp4"}


def test_demo_writes_everything(tmp_path):
    p = run("demo", "--output", tmp_path / "demo", "--frames", "60", "--json")
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    for path in r["files"].values():
        assert Path(path).is_file(), path
    assert r["jitter_after_px"] < 0.3 * r["jitter_before_px"]
