"""One clip split across workers: the same corrections, frames, timestamps and audio as a
single run, on a local two-worker Dask cluster on loopback."""

from __future__ import annotations

from fractions import Fraction

import av
import numpy as np
import pytest

import steadyframe
from steadyframe.batch.split import ClipIndex, index_clip, split_points, stabilize_split
from steadyframe.bench.synth import SynthSpec, synthesize

W, H, N, GOP = 192, 108, 60, 10


def _write(path, clip, gop=GOP):
    """h264 with a keyframe every ``gop`` frames, and 3 s of AAC audio (a 440 Hz tone: longer
    than the 2 s of video)."""
    with av.open(str(path), "w") as c:
        v = c.add_stream("libx264", rate=30)
        v.width, v.height, v.pix_fmt = W, H, "yuv420p"
        v.codec_context.gop_size = gop
        v.options = {"crf": "18", "preset": "veryfast", "sc_threshold": "0"}
        a = c.add_stream("aac", rate=48000, layout="mono")
        for img in clip.shaky_frames():
            for p in v.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                c.mux(p)
        for p in v.encode():
            c.mux(p)
        t = np.arange(48000 * 3) / 48000.0
        tone = (0.3 * np.sin(2 * np.pi * 440 * t)).astype(np.float32)
        for i in range(0, len(tone), 1024):
            fr = av.AudioFrame.from_ndarray(tone[None, i:i + 1024], format="fltp", layout="mono")
            fr.sample_rate, fr.pts = 48000, i
            for p in a.encode(fr):
                c.mux(p)
        for p in a.encode():
            c.mux(p)


@pytest.fixture(scope="module")
def long_clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("long") / "long.mp4"
    _write(path, synthesize(SynthSpec(size=(W, H), n_frames=N, path="pan", jitter="handheld",
                                      intensity="high", seed=11)))
    return path


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


def _corner_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance (px) between where the two corrections put the frame corners."""
    pts = np.array([[0, 0, 1], [W, 0, 1], [0, H, 1], [W, H, 1]], float).T

    def apply(m):
        q = m @ pts
        return q[:2] / q[2]

    return max(float(np.abs(apply(x) - apply(y)).max()) for x, y in zip(a, b))


def _stream(path):
    """(frame times, audio codec, audio end in s)."""
    with av.open(str(path)) as c:
        frames = [f.pts for f in c.decode(video=0)]
        tb = c.streams.video[0].time_base
    with av.open(str(path)) as c:
        audio, end = None, None
        if c.streams.audio:
            a = c.streams.audio[0]
            audio = a.codec_context.name
            end = max(float((p.pts + p.duration) * a.time_base) for p in c.demux(a) if p.size)
    return [p * tb for p in frames], audio, end


def test_split_points_start_at_keyframes_and_cover_the_clip(long_clip):
    index = index_clip(long_clip)
    assert len(index.pts) == N and index.keyframes == tuple(range(0, N, GOP))
    ranges = split_points(index, 4)
    assert ranges[0][0] == 0 and ranges[-1][1] == N and len(ranges) == 4
    assert all(b == c for (_, b), (c, _) in zip(ranges, ranges[1:]))
    assert all(a in index.keyframes for a, _ in ranges)
    # a clip with one keyframe cannot be cut
    assert split_points(ClipIndex(tuple(range(30)), (0,), Fraction(1, 30)), 4) == [(0, 30)]


@pytest.mark.parametrize("channel, analysis", [("orb", "parallel"), ("klt", "serial")])
def test_split_run_matches_a_single_run(long_clip, tmp_path, client, channel, analysis):
    single = steadyframe.stabilize(long_clip, tmp_path / "single.mp4", channel=channel)
    s = stabilize_split(long_clip, tmp_path / "split.mp4", client, segments=4, channel=channel)
    plan = s.pop("plan")
    assert (s["segments"], s["analysis"], s["frames"], s["frames_out"]) == (4, analysis, N, N)
    assert plan.correction.shape == single.plan.correction.shape == (N, 3, 3)
    assert _corner_error(plan.correction, single.plan.correction) < 0.01
    # the same frames at the same times, and the audio kept
    times, audio, audio_end = _stream(tmp_path / "split.mp4")
    ref_times, ref_audio, ref_audio_end = _stream(tmp_path / "single.mp4")
    assert times == ref_times and len(times) == N
    # the audio kept, cut where the video ends (2 s), as in the single run
    assert audio == ref_audio == "aac"
    assert abs(audio_end - ref_audio_end) <= 1024 / 48000 + 1e-6 and audio_end < 2.1
    assert not list(tmp_path.glob(".split*"))  # segment files removed


def test_batch_splits_long_files_only(long_clip, tmp_path, client):
    import json
    import shutil
    import sqlite3

    from steadyframe.batch import MANIFEST_NAME, run_batch

    src = tmp_path / "in"
    src.mkdir()
    shutil.copy(long_clip, src / "long.mp4")
    res = run_batch([src], tmp_path / "out", scheduler=client.scheduler.address, split=4, split_min_frames=N,
                    options={"channel": "orb"})
    assert (res.done, res.failed, res.frames) == (1, 0, N)
    with sqlite3.connect(tmp_path / "out" / MANIFEST_NAME) as db:
        (summary,) = db.execute("SELECT summary FROM files").fetchone()
    assert json.loads(summary)["segments"] == 4
    assert len(_stream(tmp_path / "out" / "long.mp4")[0]) == N
    # shorter than the threshold: one piece
    res = run_batch([src], tmp_path / "out2", scheduler=client.scheduler.address, split=4, split_min_frames=N + 1)
    with sqlite3.connect(tmp_path / "out2" / MANIFEST_NAME) as db:
        (summary,) = db.execute("SELECT summary FROM files").fetchone()
    assert res.done == 1 and "segments" not in json.loads(summary)


def _pixels(path):
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="bgr24") for f in c.decode(video=0)])


@pytest.mark.parametrize("border", ["crop", "fill"])
def test_split_pictures_equal_a_single_run_losslessly(long_clip, tmp_path, client, border):
    """Rendered losslessly, every output picture is the single run's, also where the fill
    border composes frames from neighbours on the other side of a seam."""
    opts = dict(channel="orb", border=border, codec="ffv1")
    steadyframe.stabilize(long_clip, tmp_path / "single.mkv", **opts)
    stabilize_split(long_clip, tmp_path / "split.mkv", client, segments=4, **opts)
    a, b = _pixels(tmp_path / "single.mkv"), _pixels(tmp_path / "split.mkv")
    assert a.shape == b.shape == (N, H, W, 3)
    assert np.array_equal(a, b)
