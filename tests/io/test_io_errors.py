"""Bad inputs and outputs give one-line InputError / OutputError naming the file."""

from __future__ import annotations

import os

import numpy as np
import pytest

from _iosynth import make_audio_only, make_clip, pattern_frames
from steadyframe.io import (VideoSink, check_output_path, open_source, probe,
                            read_frames, write_frames)
from steadyframe.types import InputError, OptionError, OutputError


def _input_error(src, *words):
    with pytest.raises(InputError) as ei:
        open_source(src)
    msg = str(ei.value)
    assert "\n" not in msg and str(src) in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_missing_file(tmp_path):
    _input_error(tmp_path / "nope.mp4", "no such file")


def test_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "readme.txt").write_text("x")
    _input_error(tmp_path / "empty", "no image files")


def test_text_renamed_mp4(tmp_path):
    p = tmp_path / "fake.mp4"
    p.write_text("this is not a video\n" * 100)
    _input_error(p, "not a video")


def test_empty_file(tmp_path):
    p = tmp_path / "zero.mp4"
    p.write_bytes(b"")
    _input_error(p, "not a video")


def test_no_video_stream(tmp_path):
    p = make_audio_only(tmp_path / "sound.wav")
    _input_error(p, "no video stream")
    with pytest.raises(InputError):
        probe(p)


def test_zero_frame_video(tmp_path):
    import av

    p = tmp_path / "zero.avi"
    with av.open(str(p), "w") as out:
        s = out.add_stream("mjpeg", rate=30)
        s.width, s.height, s.pix_fmt = 64, 48, "yuvj420p"
        out.start_encoding()
    _input_error(p, "has no video frames")


def _truncate(p, frac):
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * frac)])


def test_truncated_mkv_decodes_what_it_can(tmp_path):
    p = tmp_path / "t.mkv"
    write_frames(p, pattern_frames(30), 30, codec="ffv1")
    _truncate(p, 0.5)
    with open_source(p) as src:
        got = list(src)  # must not raise
        errs = src.decode_errors
    assert 5 < len(got) < 30
    assert len(errs) == 1 and "truncated" in errs[0] and "\n" not in errs[0]


def test_truncated_faststart_mp4_records_error(tmp_path):
    import av

    p = make_clip(tmp_path / "t.mp4", pattern_frames(40))
    # Re-mux with the index (moov) first, so that a truncated file stays readable.

    fs = tmp_path / "fs.mp4"
    with av.open(str(p)) as i, av.open(str(fs), "w", options={"movflags": "+faststart"}) as o:
        s = o.add_stream_from_template(i.streams.video[0])
        for pkt in i.demux(i.streams.video[0]):
            if pkt.dts is not None:
                pkt.stream = s
                o.mux(pkt)
    _truncate(fs, 0.6)
    with open_source(fs) as src:
        got = list(src)
        errs = src.decode_errors
    assert 0 < len(got) < 40
    assert errs and all("\n" not in e for e in errs)
    assert any("of the 40 frames" in e for e in errs), errs


def test_truncated_mp4_without_index(tmp_path):
    p = make_clip(tmp_path / "t.mp4", pattern_frames(20))
    _truncate(p, 0.5)  # moov atom (at the end) is gone: nothing is readable
    _input_error(p, "not a video")


def test_corrupt_middle_does_not_raise(tmp_path):
    p = make_clip(tmp_path / "c.mkv", pattern_frames(40, width=160, height=120), options={"g": "10"})
    data = bytearray(p.read_bytes())
    rng = np.random.default_rng(1)
    lo, hi = len(data) // 3, 2 * len(data) // 3
    data[lo:hi] = rng.integers(0, 256, hi - lo, dtype=np.uint8).tobytes()
    p.write_bytes(bytes(data))
    with open_source(p) as src:
        got = list(src)
        errs = src.decode_errors
    assert 0 < len(got) < 40 and errs
    assert all(f.image.shape == (120, 160, 3) for f in got)


def test_garbage_after_header_only(tmp_path):
    p = make_clip(tmp_path / "g.mkv", pattern_frames(10, width=64, height=48), options={"g": "100"})
    data = bytearray(p.read_bytes())
    # Keep the header, destroy every frame payload byte after it.
    data[400:] = bytes(len(data) - 400)
    p.write_bytes(bytes(data))
    with pytest.raises(InputError) as ei:
        with open_source(p) as src:
            list(src)
    assert "\n" not in str(ei.value) and str(p) in str(ei.value)


def test_bad_start():
    with pytest.raises(OptionError):
        open_source(".", start=-1)


# ---------------------------------------------------------------- outputs


def _output_error(fn, *words):
    with pytest.raises(OutputError) as ei:
        fn()
    msg = str(ei.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_output_dir_missing(tmp_path):
    out = tmp_path / "no" / "such" / "out.mp4"
    _output_error(lambda: check_output_path(out), "does not exist", str(out))
    _output_error(lambda: VideoSink(out, width=8, height=8, fps=30), "does not exist")


def test_output_dir_unwritable(tmp_path, monkeypatch):
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m, *a, **k: False if str(p) == str(tmp_path) else real(p, m))
    _output_error(lambda: check_output_path(tmp_path / "o.mp4"), "not writable")


def test_output_same_as_input(tmp_path):
    p = make_clip(tmp_path / "in.mp4", pattern_frames(2))
    _output_error(lambda: check_output_path(p, p), "same file as the input")
    _output_error(lambda: check_output_path(tmp_path / "." / "in.mp4", str(p)), "same file")
    link = tmp_path / "link.mp4"
    os.symlink(p, link)
    _output_error(lambda: check_output_path(link, p), "same file")


def test_output_bad_extension(tmp_path):
    _output_error(lambda: check_output_path(tmp_path / "o.avi", codec="h264"), ".avi", "h264")
    _output_error(lambda: check_output_path(tmp_path / "o.mp4", codec="ffv1"), "ffv1")
    _output_error(lambda: check_output_path(tmp_path / "o", codec="h264"), "extension")
    check_output_path(tmp_path / "o.MKV", codec="ffv1")  # case-insensitive


def test_output_is_directory(tmp_path):
    (tmp_path / "d.mp4").mkdir()
    _output_error(lambda: check_output_path(tmp_path / "d.mp4"), "directory")


def test_unknown_codec(tmp_path):
    with pytest.raises(OptionError):
        check_output_path(tmp_path / "o.mp4", codec="divx")


def test_failed_write_leaves_existing_file_untouched(tmp_path):
    out = tmp_path / "out.mp4"
    write_frames(out, pattern_frames(5), 30)
    before = out.read_bytes()
    with pytest.raises(RuntimeError):
        with VideoSink(out, width=96, height=64, fps=30) as sink:
            for f in pattern_frames(10, seed=3):
                sink.write(f)
            raise RuntimeError("boom")
    assert out.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.mp4"]  # no temp file left


def test_abort_and_success_replace(tmp_path):
    out = tmp_path / "out.mkv"
    write_frames(out, pattern_frames(3), 30, codec="ffv1")
    before = out.read_bytes()
    sink = VideoSink(out, width=96, height=64, fps=30, codec="ffv1")
    sink.write(pattern_frames(1, seed=9)[0])
    sink.abort()
    assert out.read_bytes() == before
    write_frames(out, pattern_frames(7, seed=4), 30, codec="ffv1")
    assert len(read_frames(out)) == 7
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.mkv"]


def test_no_frames_written_is_error(tmp_path):
    out = tmp_path / "o.mp4"
    _output_error(lambda: VideoSink(out, width=8, height=8, fps=30).close(), "no frames")
    assert not out.exists() and list(tmp_path.iterdir()) == []
