"""Image folders and source dispatch."""

from __future__ import annotations

import time
from fractions import Fraction

import cv2
import numpy as np
import pytest

from _iosynth import pattern_frames
from steadyframe.io import open_source, probe


def _folder(tmp_path, n=12, ext=".png"):
    d = tmp_path / "imgs"
    d.mkdir()
    frames = pattern_frames(n)
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / f"frame{i}{ext}"), f)  # frame10 must sort after frame9
    (d / "notes.txt").write_text("not an image")
    return d, frames


def test_image_folder_natural_order(tmp_path):
    d, frames = _folder(tmp_path)
    with open_source(d) as src:
        assert (src.width, src.height, src.frame_count, src.fps) == (96, 64, 12, 30.0)
        assert src.time_base == Fraction(1, 30) and src.codec == "images"
        got = list(src)
    assert [f.index for f in got] == list(range(12))
    for a, f in zip(frames, got):
        np.testing.assert_array_equal(a, f.image)
    assert got[3].time == pytest.approx(0.1)


def test_image_folder_fps_and_start(tmp_path):
    d, frames = _folder(tmp_path)
    with open_source(d, start=10, fps=12.5) as src:
        got = list(src)
        assert src.fps == 12.5
    assert [f.index for f in got] == [10, 11]
    assert got[0].time == pytest.approx(0.8)


def test_image_folder_bad_image_recorded(tmp_path):
    d, _ = _folder(tmp_path, n=3)
    (d / "frame1.png").write_bytes(b"garbage")
    cv2.imwrite(str(d / "frame2.png"), np.zeros((10, 10, 3), np.uint8))
    with open_source(d) as src:
        got = list(src)
        errs = src.decode_errors
    assert len(got) == 2 and got[1].image.shape == (64, 96, 3)
    assert any("frame1.png" in e for e in errs) and any("resized" in e for e in errs)


def test_gray_images_become_bgr(tmp_path):
    d = tmp_path / "gray"
    d.mkdir()
    cv2.imwrite(str(d / "a.png"), np.full((20, 30), 77, np.uint8))
    with open_source(d) as src:
        (f,) = list(src)
    assert f.image.shape == (20, 30, 3) and f.image.dtype == np.uint8


def test_probe_folder(tmp_path):
    d, _ = _folder(tmp_path, n=4)
    info = probe(d)
    assert info.frame_count == 4 and not info.is_live and not info.has_audio
    assert info.path == str(d)


def test_closing_a_video_while_another_thread_reads_it_ends_that_read(tmp_path):
    """Closing from one thread while another decodes stops the reader cleanly.

    (Reading on after FFmpeg freed the container used to raise or crash.)
    """
    import random
    import threading

    from _iosynth import make_clip

    rng = np.random.default_rng(0)
    path = tmp_path / "noise.mp4"
    make_clip(path, [rng.integers(0, 255, (180, 320, 3), np.uint8) for _ in range(40)])
    random.seed(1)
    problems, counts = [], []
    for _ in range(25):
        src = open_source(path)
        got = []

        def read():
            try:
                for f in src.frames(planes=True):
                    got.append(f.index)
            except Exception as e:  # noqa: BLE001 - what the test looks for
                problems.append(repr(e))

        th = threading.Thread(target=read)
        th.start()
        time.sleep(random.uniform(0.0, 0.03))
        src.close()
        th.join(timeout=10)
        assert not th.is_alive()
        counts.append(len(got))
        assert got == list(range(len(got)))  # in order, no frame twice
    assert problems == []
    assert min(counts) < 40  # some reads really were cut short
