"""audio_from: the source's audio ends up in the output."""

from __future__ import annotations

import pytest

from _iosynth import audio_duration, make_clip, pattern_frames
from steadyframe.io import VideoSink, open_source, probe, write_frames


def _restabilize(src_path, out, **kw):
    with open_source(src_path) as src:
        with VideoSink(out, width=src.width, height=src.height, fps=src.fps,
                       time_base=src.time_base, audio_from=src_path, **kw) as sink:
            for f in src:
                sink.write(f.image, f.pts)
    return sink


def test_aac_audio_copied(tmp_path):
    clip = make_clip(tmp_path / "in.mp4", pattern_frames(30), fps=30, audio_seconds=1.0)
    assert probe(clip).has_audio
    out = tmp_path / "out.mp4"
    sink = _restabilize(clip, out)
    assert sink.audio == "copy"
    assert probe(out).has_audio
    assert audio_duration(out) == pytest.approx(audio_duration(clip), abs=0.05)
    assert audio_duration(out) == pytest.approx(1.0, abs=0.05)


def test_pcm_audio_reencoded_to_aac_for_mp4(tmp_path):
    clip = make_clip(tmp_path / "in.mkv", pattern_frames(30), fps=30, codec="ffv1", pix_fmt="bgr0",
                     audio_seconds=1.0, audio_codec="pcm_s16le", audio_rate=16000)
    out = tmp_path / "out.mp4"
    sink = _restabilize(clip, out)
    assert sink.audio == "aac"
    assert audio_duration(out) == pytest.approx(1.0, abs=0.1)


def test_audio_trimmed_to_video(tmp_path):
    clip = make_clip(tmp_path / "in.mp4", pattern_frames(30), fps=30, audio_seconds=1.0)
    out = tmp_path / "half.mp4"
    write_frames(out, pattern_frames(15), 30, audio_from=clip)  # 0.5 s of video
    assert audio_duration(out) == pytest.approx(0.5, abs=0.06)


def test_audio_from_without_audio_is_fine(tmp_path):
    clip = make_clip(tmp_path / "mute.mp4", pattern_frames(5))
    out = tmp_path / "out.mp4"
    sink = _restabilize(clip, out)
    assert sink.audio is None and not probe(out).has_audio
