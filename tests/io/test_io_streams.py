"""Sources read once as they come (named pipes, devices, HTTP), and damaged tails."""

from __future__ import annotations

import os
import threading

import av
import pytest

from _iosynth import make_clip, pattern_frames
from http_once import serve_once
from steadyframe.io import open_source
from steadyframe.types import InputError

N = 12


def _feed_fifo(fifo, data: bytes) -> threading.Thread:
    def write():
        try:
            with open(fifo, "wb") as f:
                f.write(data)
        except BrokenPipeError:
            pass

    t = threading.Thread(target=write, daemon=True)
    t.start()
    return t


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
@pytest.mark.parametrize("ext", [".mkv", ".mp4"])
def test_named_pipe_is_read_once_as_a_stream(tmp_path, ext):
    clip = make_clip(tmp_path / f"c{ext}", pattern_frames(N, 64, 48))
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    t = _feed_fifo(fifo, clip.read_bytes())
    with open_source(fifo) as src:
        assert src.is_live and src.frame_count is None and (src.width, src.height) == (64, 48)
        got = list(src)
        assert src.decode_errors == []
        with pytest.raises(InputError, match="only once"):
            list(src)
    t.join(10)
    assert [f.index for f in got] == list(range(N))


def test_character_device_is_opened_by_ffmpeg_not_refused_as_empty():
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    with pytest.raises(InputError) as ei:
        open_source("/dev/null")
    assert "empty file" not in str(ei.value) and "/dev/null" in str(ei.value)


@pytest.mark.parametrize("ext,content_length", [(".ts", True), (".mkv", False), (".mkv", True)])
def test_http_source_opened_once_and_every_frame_kept(tmp_path, ext, content_length):
    clip = make_clip(tmp_path / f"c{ext}", pattern_frames(N, 64, 48))
    port, t, connections = serve_once(clip.read_bytes(), content_length=content_length)
    with open_source(f"http://127.0.0.1:{port}/c{ext}") as src:
        got = list(src)
    t.join(10)
    assert connections == [1]
    # a stream cut by the server closing the connection still delivers the
    # frames the decoder's threads hold
    assert [f.index for f in got] == list(range(N))


def _faststart_clip(path, n):
    """An H.264 MP4 with its index first (readable when truncated) and B-frames."""
    with av.open(str(path), "w", options={"movflags": "faststart"}) as out:
        s = out.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
        for i, img in enumerate(pattern_frames(n, 64, 48)):
            f = av.VideoFrame.from_ndarray(img, format="bgr24")
            f.pts = i
            for p in s.encode(f):
                out.mux(p)
        for p in s.encode(None):
            out.mux(p)
    return path


def _single_threaded_count(path) -> int:
    """Frames FFmpeg decodes from ``path`` without threads (the reference)."""
    n = 0
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        st.thread_type = "NONE"
        st.codec_context.thread_count = 1
        for pkt in c.demux(st):
            try:
                n += len(pkt.decode())
            except av.FFmpegError:
                pass
    return n


@pytest.mark.parametrize("frac", [0.7, 0.77, 0.9, 0.97])
def test_truncated_file_loses_no_decodable_frame(tmp_path, frac):
    whole = _faststart_clip(tmp_path / "w.mp4", 40).read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(whole[: int(len(whole) * frac)])
    expected = _single_threaded_count(cut)
    assert 0 < expected < 40
    with open_source(cut) as src:
        got = list(src)
        errs = src.decode_errors
    assert len(got) == expected, errs
    assert [f.index for f in got] == list(range(expected))
    pts = [f.pts for f in got]
    assert pts == sorted(set(pts))  # no frame twice
    assert any("of the 40 frames" in e for e in errs)
    with open_source(cut) as src:  # a second pass finds the same frames
        assert [f.pts for f in src] == pts


def test_only_files_and_folders_are_rereadable(tmp_path):
    clip = make_clip(tmp_path / "c.mkv", pattern_frames(N, 64, 48))
    with open_source(clip) as src:
        assert src.rereadable and src.info.rereadable
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    t = _feed_fifo(fifo, clip.read_bytes())
    with open_source(fifo) as src:
        assert not src.rereadable
        list(src)
    t.join(10)
    port, t, _ = serve_once(clip.read_bytes())
    with open_source(f"http://127.0.0.1:{port}/c.mkv") as src:
        assert not src.rereadable and not src.is_live  # a second pass would need a new connection
        list(src)
    t.join(10)


@pytest.mark.parametrize("audio_codec,out_name,how", [("aac", "o.mp4", "copy"), ("pcm_s16le", "o.mp4", "aac"),
                                                      ("pcm_s16le", "o.mkv", "copy")])
def test_audio_of_a_pipe_comes_from_the_one_reading(tmp_path, audio_codec, out_name, how):
    from _iosynth import audio_duration

    from steadyframe.io import VideoSink

    clip = make_clip(tmp_path / "a.mkv", pattern_frames(30, 64, 48), audio_seconds=1.0, audio_codec=audio_codec)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    t = _feed_fifo(fifo, clip.read_bytes())
    out = tmp_path / out_name
    with open_source(fifo) as src:
        assert src.has_audio and src.audio_feed() is not None
        with VideoSink(out, width=src.width, height=src.height, fps=src.fps, time_base=src.time_base,
                       audio_from=src) as sink:
            for f in src:
                sink.write(f.image, f.pts)
    t.join(10)
    assert sink.audio == how
    assert audio_duration(out) == pytest.approx(audio_duration(clip), abs=0.05)


def test_a_path_to_a_pipe_is_not_opened_again_for_its_audio(tmp_path, caplog):
    from steadyframe.io import VideoSink

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)  # no writer: opening it would wait for ever
    made = []

    def make():
        with VideoSink(tmp_path / "o.mp4", width=64, height=48, fps=30, audio_from=fifo) as sink:
            sink.write(pattern_frames(1, 64, 48)[0])
        made.append(sink.audio)

    t = threading.Thread(target=make, daemon=True)
    t.start()
    t.join(20)
    assert not t.is_alive(), "the sink waits on the pipe"
    assert made == [None]
    assert "read only once" in caplog.text
