"""A simulated camera played in real time through the live pipeline: latency bound, jitter, recording."""

from __future__ import annotations

import time

import numpy as np
import pytest

from steadyframe.bench.jitter import path_jitter, residual_jitter
from steadyframe.io import read_frames
from steadyframe.live import LiveSession, SimulatedCamera

from live_helpers import FPS, shaky


@pytest.mark.parametrize("latency_frames", [3])
def test_simulated_camera_latency_within_bound_and_jitter_drops(latency_frames):
    clip, frames, ideal = shaky(160)
    cam = SimulatedCamera(frames, FPS, ends=True)
    t0 = time.monotonic()
    with LiveSession(cam, latency_frames=latency_frames, keep=True) as s:
        assert s.wait(20), "the live session did not finish"
    elapsed = time.monotonic() - t0
    st = s.stats()
    assert s.error is None and st["state"] == "ended"
    assert elapsed >= 0.9 * len(frames) / FPS  # played in real time, not as fast as possible
    outs = s.outputs
    assert len(outs) == st["frames_processed"] == len(frames) - st["dropped"]
    assert st["dropped"] <= 8
    # added latency: frame captured -> stabilized frame available
    lat = np.array([o.latency for o in outs[:-latency_frames]])  # the flushed tail waits for no one
    lookahead_s = latency_frames / FPS
    proc_s = st["processing_ms"] / 1000.0
    bound = lookahead_s + 1.0 / FPS + 4 * proc_s + 0.03  # lookahead + one frame queued + processing
    assert np.median(lat) >= lookahead_s - 0.01  # it really waits for its lookahead ...
    assert np.percentile(lat, 95) <= bound, (np.percentile(lat, 95), bound)  # ... and no longer
    assert np.median(lat) <= lookahead_s + 0.5 / FPS + 2 * proc_s + 0.02
    # the shake is removed: jitter against the known truth drops.  Exact, from the transforms:
    # output i = transform_i applied to shaky i, and shaky i = jitter_i applied to ideal i
    idx = [o.source_index for o in outs]
    assert idx == sorted(idx) and None not in idx
    size = clip.size
    before = path_jitter(clip.jitter[idx], size)
    after = path_jitter(np.stack([o.transform @ clip.jitter[i] for o, i in zip(outs, idx)]), size)
    # and measured from the pictures (a stretch of 40 frames, registration is slow)
    part = slice(60, 100)
    img_before = residual_jitter((frames[i] for i in idx[part]), (ideal[i] for i in idx[part])).rms_px
    img_after = residual_jitter((o.image for o in outs[part]), (ideal[i] for i in idx[part])).rms_px
    print(f"residual jitter {before:.3f} -> {after:.3f} px (transforms), "
          f"{img_before:.3f} -> {img_after:.3f} px (images)")
    assert after < 0.5 * before, (before, after)
    assert img_after < 0.6 * img_before, (img_before, img_after)


def test_video_file_plays_at_its_frame_rate_and_is_recorded(tmp_path):
    from steadyframe.bench.synth import write_clip

    clip, _, _ = shaky(60)
    paths = write_clip(clip, tmp_path / "clip")
    out = tmp_path / "live.mp4"
    t0 = time.monotonic()
    with LiveSession(str(paths["shaky"]), latency_frames=2, record=out) as s:
        assert s.wait(15)
    elapsed = time.monotonic() - t0
    assert s.stats()["state"] == "ended" and s.error is None
    assert elapsed >= 0.9 * 60 / FPS
    assert out.exists() and not list(tmp_path.glob(".live.*"))  # atomic: no temporary left
    got = read_frames(out)
    assert len(got) == s.stats()["frames_recorded"] == s.frames_processed
    assert got[0].shape == (180, 320, 3)


def test_loop_keeps_playing_a_file(tmp_path):
    from steadyframe.bench.synth import write_clip

    clip, _, _ = shaky(20, seed=7)
    paths = write_clip(clip, tmp_path / "clip")
    with LiveSession(str(paths["shaky"]), latency_frames=1, capture=dict(loop=True, fps=120.0)) as s:
        deadline = time.monotonic() + 10
        while s.frames_processed < 50 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert s.running and s.frames_processed >= 50  # past the end of the 20-frame file
