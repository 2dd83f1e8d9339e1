"""stabilize() end to end on clips with exact ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

import steadyframe as sf
from steadyframe.api import stabilize
from steadyframe.bench.jitter import residual_jitter_files
from steadyframe.io import probe, read_frames
from steadyframe.transforms_log import read_log


def test_stabilize_removes_most_jitter_and_keeps_frame_count(shaky_clip, tmp_path):
    out = tmp_path / "out.mp4"
    res = stabilize(shaky_clip["shaky"], out, transforms=tmp_path / "t.jsonl", plot=tmp_path / "p.png",
                    panels=tmp_path / "panels.mp4")
    before = residual_jitter_files(shaky_clip["shaky"], shaky_clip["ideal"]).rms_px
    after = residual_jitter_files(out, shaky_clip["ideal"]).rms_px
    # measured: about 3.3 px -> 0.1 px on this clip
    assert before > 1.5
    assert after < 0.2 * before, (before, after)
    n_in = probe(shaky_clip["shaky"]).frame_count
    assert res.summary["frames"] == n_in == res.summary["frames_out"] == probe(out).frame_count
    assert probe(tmp_path / "panels.mp4").frame_count == n_in
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert res.summary["motion_intensity"] == "high"
    assert res.summary["fell_back"] == 0
    assert res.summary["mean_inliers"] > 50


def test_estimated_motion_matches_ground_truth(shaky_clip, tmp_path):
    res = stabilize(shaky_clip["shaky"], tmp_path / "o.mp4")
    truth = shaky_clip["clip"].motions()
    est = np.stack([r.motion for r in res.reports[1:]])
    w, h = shaky_clip["clip"].size
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T

    def apply(m):
        p = m @ corners
        return p[:2] / p[2]

    err = [np.abs(apply(e) - apply(t)).max() for e, t in zip(est, truth)]
    # h264-compressed frames; measured worst corner error about 0.1 px
    assert np.median(err) < 0.1, np.median(err)
    assert np.max(err) < 0.4, np.max(err)


def test_transforms_log_round_trip_rerenders_identically(shaky_clip_lossless, tmp_path):
    src = shaky_clip_lossless["shaky"]
    a, b = tmp_path / "a.mkv", tmp_path / "b.mkv"
    log = tmp_path / "t.csv"
    stabilize(src, a, codec="ffv1", transforms=log)
    stabilize(src, b, codec="ffv1", from_transforms=log)
    fa, fb = read_frames(a), read_frames(b)
    assert len(fa) == len(fb) == len(read_frames(src))
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb))
    back = read_log(log)
    assert len(back.reports) == len(fa)
    assert back.header["config"]["channel"]["name"] == "klt"


def test_rerender_with_other_smoother_changes_output_without_reanalysis(shaky_clip_lossless, tmp_path):
    src = shaky_clip_lossless["shaky"]
    log = tmp_path / "t.jsonl"
    r1 = stabilize(src, tmp_path / "a.mkv", codec="ffv1", transforms=log)
    r2 = stabilize(src, tmp_path / "b.mkv", codec="ffv1", from_transforms=log, smoother="lock", border="black")
    np.testing.assert_allclose(np.stack([r.motion for r in r1.reports]), np.stack([r.motion for r in r2.reports]))
    assert not np.allclose(r1.plan.correction, r2.plan.correction)
    # lock = compensate straight back to frame 0
    np.testing.assert_allclose(r2.plan.correction @ r2.plan.trajectory, np.tile(np.eye(3), (len(r2.reports), 1, 1)),
                               atol=1e-9)


@pytest.mark.parametrize("smoother", ["gaussian", "kalman", "average", "median", "kalman-median", "l1"])
def test_each_smoother_lowers_residual_jitter(shaky_clip_lossless, tmp_path, smoother):
    """The smoother's own effect, so with the uncovered area left black (no zoom that varies with
    the path; the border policies are pinned down by their own tests)."""
    out = tmp_path / "o.mkv"
    stabilize(shaky_clip_lossless["shaky"], out, codec="ffv1", smoother=smoother, border="black")
    before = residual_jitter_files(shaky_clip_lossless["shaky"], shaky_clip_lossless["ideal"]).rms_px
    after = residual_jitter_files(out, shaky_clip_lossless["ideal"]).rms_px
    assert after < 0.5 * before, (smoother, before, after)


@pytest.mark.parametrize("border", ["crop", "adaptive"])
def test_crop_borders_never_show(shaky_clip_lossless, tmp_path, border):
    out = tmp_path / "o.mkv"
    res = stabilize(shaky_clip_lossless["shaky"], out, codec="ffv1", border=border)
    assert res.summary["max_zoom"] > 1.0
    from steadyframe.warp import required_zoom

    w, h = shaky_clip_lossless["clip"].size
    # every output pixel samples inside the input frame: no further zoom needed
    assert np.all(required_zoom(res.plan.correction, (w, h)) <= 1.0 + 1e-6)
    from steadyframe.warp import warp_frame

    white = np.full((h, w, 3), 255, np.uint8)
    for W in res.plan.correction:
        # a white input warped the way the video was: black would be border showing
        assert (warp_frame(white, W, "black")[1:-1, 1:-1] < 128).mean() == 0.0
    assert len(read_frames(out)) == len(res.plan.correction)


def test_streaming_stabilizer_lags_by_lookahead_and_reduces_jitter(shaky_clip_lossless):
    from steadyframe.bench.jitter import residual_jitter

    frames = read_frames(shaky_clip_lossless["shaky"])
    ideal = read_frames(shaky_clip_lossless["ideal"])
    stab = sf.Stabilizer(lookahead=5, radius=10)
    out = []
    for i, f in enumerate(frames):
        ready = stab.push(f, i / 30)
        for r in ready:
            assert r.index == i - 5
            assert r.latency_frames == 5
        out += ready
    out += stab.flush()
    assert [o.index for o in out] == list(range(len(frames)))
    before = residual_jitter(frames, ideal).rms_px
    after = residual_jitter([o.image for o in out], ideal).rms_px
    assert after < 0.5 * before, (before, after)


@pytest.mark.parametrize("preset", ["mine", "uav", "handheld", "realtime"])
def test_presets_run_and_lower_jitter(shaky_clip_lossless, tmp_path, preset):
    out = tmp_path / "o.mkv"
    res = sf.stabilize(shaky_clip_lossless["shaky"], out, preset=preset, codec="ffv1")
    assert res.config.preset == preset
    before = residual_jitter_files(shaky_clip_lossless["shaky"], shaky_clip_lossless["ideal"]).rms_px
    after = residual_jitter_files(out, shaky_clip_lossless["ideal"]).rms_px
    assert after < 0.6 * before, (preset, before, after)


def test_one_pass_equals_two_pass(shaky_clip_lossless, tmp_path):
    """A window smoother needs only `radius` future frames: one decode gives the two-pass result."""
    from steadyframe.config import build_config
    from steadyframe.engine import one_pass_lookahead, plan_clip

    cfg = build_config(radius=8, border="black")
    assert one_pass_lookahead(cfg) == 8
    res = stabilize(shaky_clip_lossless["shaky"], tmp_path / "a.mkv", config=cfg)
    assert res.summary["passes"] == 1
    motions = np.stack([r.motion for r in res.reports[1:]])
    two = plan_clip(motions, shaky_clip_lossless["clip"].size, cfg)
    np.testing.assert_allclose(res.plan.correction, two.correction, atol=1e-7)


class _Cancelled(Exception):
    pass


@pytest.mark.parametrize("stage,options", [("analyze", {"border": "crop"}), ("render", {"border": "crop"}),
                                           ("stabilize", {"border": "black"}), ("stabilize", {"lookahead": 10})])
def test_an_exception_from_progress_stops_the_run_and_its_reading_thread(shaky_clip, tmp_path, stage, options):
    """A progress callback may cancel a run by raising: the exception comes
    out of stabilize(), no output appears, and the decoding thread is gone
    before the source is closed (it used to read on from a closed file)."""
    import threading

    def cancel(st, done, total):
        if st == stage and done == 3:
            raise _Cancelled

    out = tmp_path / "o.mp4"
    with pytest.raises(_Cancelled):
        stabilize(shaky_clip["shaky"], out, progress=cancel, **options)
    assert not out.exists()
    assert not [t for t in threading.enumerate() if t.name == "sf-prefetch" and t.is_alive()]


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="no named pipes")
def test_default_from_a_pipe_is_one_pass_with_the_file_runs_corrections(shaky_clip_lossless, tmp_path):
    """The default policy looks a bounded number of frames ahead: a stream read once (a named pipe)
    gets, in one pass, the corrections that two passes over the file give."""
    import os
    import threading

    src = shaky_clip_lossless["shaky"]
    two = stabilize(src, tmp_path / "a.mkv")
    fifo = tmp_path / "in.pipe"
    os.mkfifo(fifo)
    def feed():
        with open(fifo, "wb") as f, open(src, "rb") as g:
            f.write(g.read())

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    one = stabilize(fifo, tmp_path / "b.mkv")
    feeder.join(10)
    assert (one.summary["passes"], two.summary["passes"]) == (1, 2)
    w, h = shaky_clip_lossless["clip"].size
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    pa, pb = one.plan.correction @ corners, two.plan.correction @ corners
    assert np.abs(pa[:, :2] / pa[:, 2:] - pb[:, :2] / pb[:, 2:]).max() < 0.01
    assert one.summary["frames_out"] == two.summary["frames_out"] == probe(src).frame_count
