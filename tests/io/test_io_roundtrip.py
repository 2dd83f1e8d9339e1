"""Encode with VideoSink, decode with open_source: pixels, counts, codecs."""

from __future__ import annotations

import numpy as np
import pytest

from _iosynth import pattern_frames
from steadyframe.io import (Frame, VideoSink, open_source, probe, read_frames,
                            write_frames)


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def test_ffv1_bit_exact(tmp_path):
    frames = pattern_frames(12)
    p = tmp_path / "a.mkv"
    assert write_frames(p, frames, 30, codec="ffv1") == 12
    back = read_frames(p)
    assert len(back) == 12
    assert probe(p).frame_count == 12  # Matroska: counted by demuxing
    for a, b in zip(frames, back):
        assert b.dtype == np.uint8 and b.flags.c_contiguous
        np.testing.assert_array_equal(a, b)


def test_ffv1_odd_size_bit_exact(tmp_path):
    frames = pattern_frames(5, width=65, height=47)
    p = tmp_path / "odd.mkv"
    write_frames(p, frames, 25, codec="ffv1")
    back = read_frames(p)
    assert [b.shape for b in back] == [(47, 65, 3)] * 5
    np.testing.assert_array_equal(np.stack(frames), np.stack(back))


def test_h264_close_and_count(tmp_path):
    frames = pattern_frames(40)
    p = tmp_path / "a.mp4"
    with VideoSink(p, width=96, height=64, fps=30, crf=18) as sink:
        for f in frames:
            sink.write(f)
    assert sink.frames_written == 40
    with open_source(p) as src:
        assert (src.width, src.height, src.frame_count) == (96, 64, 40)
        assert src.fps == pytest.approx(30.0)
        assert src.codec == "h264" and not src.is_live and not src.has_audio
        got = list(src)
        assert src.decode_errors == []
    assert [f.index for f in got] == list(range(40))
    assert all(isinstance(f, Frame) and f.image.shape == (64, 96, 3) for f in got)
    assert min(psnr(a, f.image) for a, f in zip(frames, got)) > 30


def test_h264_odd_size_is_padded(tmp_path):
    frames = pattern_frames(6, width=65, height=47)
    p = tmp_path / "odd.mp4"
    with VideoSink(p, width=65, height=47, fps=30) as sink:
        assert (sink.encoded_width, sink.encoded_height) == (66, 48)
        for f in frames:
            sink.write(f)
    back = read_frames(p)
    assert len(back) == 6 and back[0].shape == (48, 66, 3)
    assert psnr(frames[3], back[3][:47, :65]) > 30


@pytest.mark.parametrize("codec,ext", [
    ("mjpeg", ".avi"), ("mjpeg", ".mkv"), ("mjpeg", ".mov"), ("hevc", ".mkv"), ("hevc", ".mp4"),
    ("h264", ".mkv"), ("h264", ".mov"), ("h264", ".m4v"), ("ffv1", ".avi"), ("h264", ".mp4"),
])
def test_other_codecs(tmp_path, codec, ext):
    frames = pattern_frames(8)
    p = tmp_path / f"c{ext}"
    write_frames(p, frames, 24, codec=codec)
    info = probe(p)
    assert (info.width, info.height) == (96, 64)
    assert info.fps == pytest.approx(24.0)
    back = read_frames(p)
    assert len(back) == 8
    assert psnr(frames[4], back[4]) > 28


def test_constant_fps_without_pts(tmp_path):
    p = tmp_path / "cfr.mp4"
    write_frames(p, pattern_frames(10), 25)
    with open_source(p) as src:
        times = [f.time for f in src]
    np.testing.assert_allclose(np.diff(times), 1 / 25, atol=1e-6)


def test_ntsc_rate_snapped(tmp_path):
    p = tmp_path / "ntsc.mp4"
    write_frames(p, pattern_frames(5), 30000 / 1001)
    assert probe(p).fps == pytest.approx(30000 / 1001, abs=1e-6)


def test_start_and_reiteration(tmp_path):
    p = tmp_path / "a.mkv"
    frames = pattern_frames(10)
    write_frames(p, frames, 30, codec="ffv1")
    with open_source(p, start=4) as src:
        first = [f.index for f in src]
        second = list(src)
    assert first == list(range(4, 10))
    assert [f.index for f in second] == list(range(4, 10))
    np.testing.assert_array_equal(second[0].image, frames[4])


def test_read_frames_max(tmp_path):
    p = tmp_path / "a.mkv"
    write_frames(p, pattern_frames(10), 30, codec="ffv1")
    assert len(read_frames(p, max_frames=3)) == 3


def test_write_rejects_wrong_shape(tmp_path):
    with pytest.raises(ValueError):
        with VideoSink(tmp_path / "x.mp4", width=96, height=64, fps=30) as sink:
            sink.write(np.zeros((10, 10, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_write_frames_accepts_frame_objects(tmp_path):
    a = tmp_path / "a.mkv"
    write_frames(a, pattern_frames(6), 30, codec="ffv1")
    b = tmp_path / "b.mkv"
    with open_source(a) as src:
        n = write_frames(b, src, src.fps, time_base=src.time_base, codec="ffv1")
    assert n == 6
    np.testing.assert_array_equal(np.stack(read_frames(a)), np.stack(read_frames(b)))


def test_gray_and_strided_input(tmp_path):
    p = tmp_path / "g.mkv"
    big = pattern_frames(3, width=192, height=64)
    with VideoSink(p, width=96, height=64, fps=30, codec="ffv1") as sink:
        sink.write(big[0][:, ::2])               # non-contiguous view
        sink.write(big[1][:, :96, 0].copy())     # gray
    back = read_frames(p)
    np.testing.assert_array_equal(back[0], big[0][:, ::2])
    assert (back[1][..., 0] == back[1][..., 2]).all()
