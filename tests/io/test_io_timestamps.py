"""Variable frame rate: timestamps given to VideoSink come back unchanged."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from _iosynth import make_clip, pattern_frames, video_pts
from steadyframe.io import VideoSink, open_source

# Irregular gaps (in 1/90000 s): 30 fps, 15 fps, 60 fps and odd ones mixed.
GAPS = [3000, 3000, 6000, 1500, 1500, 4500, 3003, 2997, 9000, 3000, 1501, 3000]
PTS_90K = [int(v) for v in np.concatenate([[0], np.cumsum(GAPS)])]


@pytest.mark.parametrize("ext", [".mp4", ".mov"])
def test_vfr_pts_preserved_exactly(tmp_path, ext):
    frames = pattern_frames(len(PTS_90K))
    src_path = make_clip(tmp_path / f"vfr_src{ext}", frames, pts=PTS_90K, time_base=Fraction(1, 90000))
    out = tmp_path / f"vfr_out{ext}"
    with open_source(src_path) as src:
        in_frames = list(src)
        assert [f.pts for f in in_frames] == PTS_90K
        with VideoSink(out, width=src.width, height=src.height, fps=src.fps,
                       time_base=src.time_base) as sink:
            for f in in_frames:
                sink.write(f.image, f.pts)
    with open_source(out) as back:
        got = list(back)
        assert back.time_base == Fraction(1, 90000)
    assert len(got) == len(in_frames)
    assert [f.pts for f in got] == PTS_90K
    assert [f.time for f in got] == [f.time for f in in_frames]


def test_vfr_mkv_millisecond_precision(tmp_path):
    pts_ms = [0, 33, 66, 133, 150, 167, 300, 333, 367]
    out = tmp_path / "vfr.mkv"
    with VideoSink(out, width=96, height=64, fps=30, time_base=Fraction(1, 1000), codec="ffv1") as sink:
        for img, p in zip(pattern_frames(len(pts_ms)), pts_ms):
            sink.write(img, p)
    pts, tb = video_pts(out)
    assert tb == Fraction(1, 1000) and pts == pts_ms


def test_vfr_h264_mkv_from_90k(tmp_path):
    out = tmp_path / "vfr264.mkv"
    with VideoSink(out, width=96, height=64, fps=30, time_base=Fraction(1, 90000)) as sink:
        for img, p in zip(pattern_frames(len(PTS_90K)), PTS_90K):
            sink.write(img, p)
    with open_source(out) as back:
        times = [f.time for f in back]
    np.testing.assert_allclose(times, np.array(PTS_90K) / 90000, atol=1e-3)


def test_nonzero_start_pts_kept(tmp_path):
    start = 5 * 90000
    pts = [start + 3000 * i for i in range(6)]
    out = tmp_path / "late.mp4"
    with VideoSink(out, width=96, height=64, fps=30, time_base=Fraction(1, 90000)) as sink:
        for img, p in zip(pattern_frames(6), pts):
            sink.write(img, p)
    with open_source(out) as back:
        assert [f.time for f in back] == pytest.approx([p / 90000 for p in pts])


def test_non_increasing_pts_keeps_every_frame(tmp_path):
    out = tmp_path / "dup.mkv"
    with VideoSink(out, width=96, height=64, fps=30, time_base=Fraction(1, 1000), codec="ffv1") as sink:
        for img, p in zip(pattern_frames(5), [0, 33, 33, 20, 100]):
            sink.write(img, p)
    pts, _ = video_pts(out)
    assert pts == [0, 33, 34, 35, 100]
