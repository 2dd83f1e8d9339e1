"""Decoding to I420 planes and encoding them back: the colour-conversion-free path."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from _iosynth import make_clip, pattern_frames
from steadyframe.io import Frame, VideoSink, open_source


def _planes_of(path, **kw):
    with open_source(path) as src:
        return list(src.frames(planes=True, **kw))


def test_h264_frames_come_as_planes_and_convert_on_demand(tmp_path):
    frames = pattern_frames(6, width=96, height=64)
    p = make_clip(tmp_path / "a.mp4", frames)
    got = _planes_of(p)
    with open_source(p) as src:
        bgr = [f.image for f in src]          # the default iteration: BGR
    assert len(got) == len(bgr) == 6
    for f, ref in zip(got, bgr):
        assert f.yuv is not None and f.yuv.shape == (96, 96) and f.yuv.dtype == np.uint8
        assert f.shape == (64, 96)
        np.testing.assert_array_equal(f.luma, f.yuv[:64])
        # the lazy BGR image is the decoded picture (OpenCV and swscale round differently)
        assert f.image.shape == (64, 96, 3)
        assert np.abs(f.image.astype(int) - ref).mean() < 2.0
        assert f.image is f.image            # converted once, kept


@pytest.mark.parametrize("kind", ["odd", "rotated", "rgb"])
def test_pictures_that_cannot_come_as_planes_come_as_bgr(tmp_path, kind):
    if kind == "odd":
        p = make_clip(tmp_path / "o.mkv", pattern_frames(3, width=65, height=47), codec="ffv1", pix_fmt="bgr0")
    elif kind == "rotated":
        p = make_clip(tmp_path / "r.mp4", pattern_frames(3), rotation=90)
    else:
        p = make_clip(tmp_path / "b.mkv", pattern_frames(3), codec="ffv1", pix_fmt="bgr0")
    got = _planes_of(p)
    assert len(got) == 3
    for f in got:
        assert f.yuv is None
        assert f.image.ndim == 3
        np.testing.assert_array_equal(f.luma, cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY))
    if kind == "rotated":
        assert got[0].image.shape[:2] == (96, 64)


def test_frame_needs_pixels():
    with pytest.raises(ValueError):
        Frame(None, 0)


def test_write_i420_stores_planes_unchanged(tmp_path):
    """Lossless H.264 (qp 0) of planes written with write_i420 decodes to the same planes."""
    rng = np.random.default_rng(3)
    planes = [cv2.cvtColor(f, cv2.COLOR_BGR2YUV_I420) for f in pattern_frames(5, width=64, height=48)]
    planes[2] = rng.integers(16, 236, planes[2].shape, dtype=np.uint8)
    p = tmp_path / "q.mp4"
    with VideoSink(p, width=64, height=48, fps=30, crf=0) as sink:
        assert sink.takes_i420
        for i, y in enumerate(planes):
            sink.write_i420(y, pts=i)
        with pytest.raises(ValueError):
            sink.write_i420(planes[0][:-1])
    back = _planes_of(p)
    assert len(back) == 5
    for a, b in zip(planes, back):
        np.testing.assert_array_equal(a, b.yuv)


def test_write_i420_converts_for_rgb_codecs(tmp_path):
    y = cv2.cvtColor(pattern_frames(1, width=64, height=48)[0], cv2.COLOR_BGR2YUV_I420)
    p = tmp_path / "q.mkv"
    with VideoSink(p, width=64, height=48, fps=30, codec="ffv1") as sink:
        assert not sink.takes_i420
        sink.write_i420(y)
    with open_source(p) as src:
        (f,) = list(src)
    np.testing.assert_array_equal(f.image, cv2.cvtColor(y, cv2.COLOR_YUV2BGR_I420))
