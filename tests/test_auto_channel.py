"""The ``direct`` and ``auto`` channels, and the analyzer's channel record and feedback hook."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from steadyframe.analysis import MotionAnalyzer
from steadyframe.bench import accuracy as A
from steadyframe.bench.lowtexture import cloudy_sky, plaster_wall
from steadyframe.bench.photos import load_photo
from steadyframe.config import ChannelConfig, build_config
from steadyframe.features import CHANNELS, make_channel
from steadyframe.features.auto import AutoChannel, direct_trust, ladder, measure_scene
from steadyframe.features.direct_align import align_frames
from steadyframe.types import FitStatus

SIZE = (320, 240)


def _gray(bgr):
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


@pytest.fixture(scope="module")
def sky():
    return _bench(cloudy_sky(0, 600))


def _bench(img):
    # a BenchImage from an in-memory picture (same cutting as the bench's)
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "scene.png"
        cv2.imwrite(str(p), img)
        tfs = A.transforms("paired") + [A.Transform("t", 1, 6.0, -4.0, 120.0)]
        return A.load_bench_image(str(p), SIZE, tfs)


@pytest.mark.parametrize("tx,ty,theta", [(2.5, 1.5, 0.0), (-50.0, 30.0, 0.0), (0.0, 0.0, 45.0), (0.0, 0.0, -15.0),
                                         (6.0, -4.0, 120.0)])
def test_direct_alignment_recovers_rotation_and_shift_on_a_textureless_sky(sky, tx, ty, theta):
    a, b = A.make_pair(sky, A.Transform("t", 1, tx, ty, theta))
    est = align_frames(_gray(a), _gray(b))
    assert est, est.reason
    etx, ety, eth = A.decompose(est.matrix, SIZE)
    assert abs(etx - tx) < 0.1 and abs(ety - ty) < 0.1
    assert abs((eth - theta + 180) % 360 - 180) < 0.05


def test_direct_alignment_refuses_uniform_and_unrelated_frames():
    flat = np.full((240, 320), 128, np.uint8)
    assert not align_frames(flat, flat)
    rng = np.random.default_rng(0)
    n1, n2 = (np.clip(128 + rng.normal(0, 8, (240, 320)), 0, 255).astype(np.uint8) for _ in range(2))
    est = align_frames(n1, n2)
    assert not est and "correlation" in est.reason


def test_direct_channel_gives_grid_pairs_of_the_motion(sky):
    a, b = A.make_pair(sky, A.Transform("t", 1, 4.0, -3.0, 10.0))
    ch = make_channel(ChannelConfig(name="direct"))
    c = ch.pair(_gray(a), _gray(b))
    assert len(c) >= 12
    M = A.rigid_matrix(4.0, -3.0, 10.0, SIZE)
    mapped = np.c_[c.src, np.ones(len(c))] @ M.T
    assert np.abs(mapped[:, :2] - c.dst).max() < 0.2
    assert 0.5 < ch.last_correlation <= 1.0


def test_scene_measure_tells_textured_low_texture_and_dark():
    photo = cv2.resize(load_photo("astronaut"), SIZE)
    assert measure_scene(_gray(photo)).kind == "textured"
    wall = _gray(cv2.resize(plaster_wall(0, 600), SIZE))
    assert measure_scene(wall).kind == "low-texture"
    dark = (_gray(photo) * 0.08).astype(np.uint8)
    m = measure_scene(dark)
    assert m.kind == "dark" and m.light < 20
    assert ladder("textured", ["klt", "sift", "direct"]) == ["klt", "direct", "sift"]
    assert ladder("low-texture", ["klt", "sift", "direct"]) == ["klt", "direct", "sift"]
    assert direct_trust("textured") > direct_trust("low-texture") == direct_trust("dark") == direct_trust("blurred")
    assert measure_scene(cv2.GaussianBlur(_gray(photo), (0, 0), 3.0)).kind == "blurred"


def test_auto_uses_klt_on_texture_and_direct_where_keypoints_fail(sky):
    photo = cv2.resize(load_photo("astronaut"), (500, 400))[50:290, 60:380].copy()
    M = A.rigid_matrix(3.0, -2.0, 1.0, SIZE)
    moved = cv2.warpAffine(photo, M[:2], SIZE, flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    cfg = build_config(channel="auto", model="rigid", scale=1.0)
    an = MotionAnalyzer(cfg, *SIZE)
    assert an.analyze(photo, 0).status == FitStatus.FIRST
    rep = an.analyze(moved, 1)
    assert rep.status == FitStatus.OK and rep.channel == "klt"
    assert np.allclose(A.decompose(rep.motion, SIZE), (3.0, -2.0, 1.0), atol=0.05)
    # a 45 degree turn of a textureless sky: KLT cannot, direct alignment can
    an.reset()
    a, b = A.make_pair(sky, A.Transform("rotation", 7, 0.0, 0.0, 45.0))
    an.analyze(a, 0)
    rep = an.analyze(b, 1)
    assert rep.status == FitStatus.OK and rep.channel == "direct"
    assert abs(A.decompose(rep.motion, SIZE)[2] - 45.0) < 0.05


def test_auto_does_not_flap_between_channels_on_alternating_scenes(sky):
    # frames alternate between a textured photo and a textureless sky, moving by 1 px
    photo = cv2.resize(load_photo("astronaut"), (500, 400))
    ch = AutoChannel(ChannelConfig(name="auto"))
    kinds, used = [], []
    for i in range(16):
        if i % 2:
            g = _gray(A.make_pair(sky, A.Transform("t", 1, float(i), 0.0, 0.0))[1])
        else:
            g = _gray(photo[50 + i:290 + i, 60:380])
        ch.step(g)
        kinds.append(measure_scene(g).kind)
        used.append(ch._kind)
    assert len(set(kinds)) == 2                     # the scene flips every frame ...
    assert len(set(used)) == 1                      # ... the scene class held does not


def test_auto_skips_a_channel_that_cannot_be_built(monkeypatch, sky):
    def broken(cfg):
        raise ImportError("this runtime is not installed")

    monkeypatch.setitem(CHANNELS._items, "superpoint", broken)
    ch = AutoChannel(ChannelConfig(name="auto"))
    assert ch._get("superpoint") is None
    assert "superpoint" not in ch.available()
    a, b = A.make_pair(sky, A.Transform("t", 1, 2.0, 1.0, 0.0))
    assert len(ch.pair(_gray(a), _gray(b))) >= 12


def test_analyzer_records_the_channel_and_feeds_reports_back():
    seen = []

    class Recording:
        name = "recording"

        def __init__(self):
            self.inner = make_channel(ChannelConfig(name="klt"))
            self.last_used = ""

        def reset(self):
            self.inner.reset()

        def step(self, gray):
            self.last_used = "klt-inside"
            return self.inner.step(gray)

        def pair(self, a, b):
            return self.inner.pair(a, b)

        def feedback(self, rep):
            seen.append((rep.index, rep.status, rep.channel))

    photo = cv2.resize(load_photo("astronaut"), SIZE)
    an = MotionAnalyzer(build_config(channel="klt", scale=1.0), *SIZE)
    an.channel = Recording()
    an.reset()
    for i in range(3):
        an.analyze(np.roll(photo, i, axis=1), i)
    assert [s[0] for s in seen] == [0, 1, 2]
    assert seen[0][1] == FitStatus.FIRST and seen[2][1] == FitStatus.OK
    assert all(s[2] == "klt-inside" for s in seen)
    plain = MotionAnalyzer(build_config(channel="orb", scale=1.0), *SIZE)
    assert plain.analyze(photo, 0).channel == "orb"


def test_auto_follows_a_stream_through_textured_and_textureless_scenes(sky):
    photo = cv2.resize(load_photo("astronaut"), (600, 500))
    # a sky blurred until KLT finds nothing to track in it
    sky_canvas = cv2.GaussianBlur(cloudy_sky(1, 700), (0, 0), 3.0)
    frames, truth = [], []
    for i in range(30):
        src = sky_canvas if 10 <= i < 20 else photo
        x, y = 40 + 1.5 * i, 30 + 0.75 * i        # the camera pans: content moves by (-1.5, -0.75)
        M = np.array([[1.0, 0.0, -x], [0.0, 1.0, -y]])
        frames.append(cv2.warpAffine(src, M, SIZE, flags=cv2.INTER_CUBIC))
    an = MotionAnalyzer(build_config(channel="auto", model="rigid", scale=1.0), *SIZE)
    reps = [an.analyze(f, i) for i, f in enumerate(frames)]
    for r in reps[1:]:
        if r.index in (10, 20):                  # the cuts between scenes
            continue
        assert r.status == FitStatus.OK, (r.index, r.reason)
        tx, ty, th = A.decompose(r.motion, SIZE)
        tol = 0.15 if 10 < r.index < 20 else 0.1
        assert abs(tx + 1.5) < tol and abs(ty + 0.75) < tol and abs(th) < 0.05, (r.index, r.channel)
    used = [r.channel for r in reps]
    assert used[1:10] == ["klt"] * 9 and used[21:] == ["klt"] * 9
    assert used[11:20] == ["direct"] * 9
    assert sum(a != b for a, b in zip(used, used[1:])) <= 4


def test_auto_tries_the_whole_ladder_only_now_and_then_on_a_blank_stream(monkeypatch):
    calls = []
    ch = AutoChannel(ChannelConfig(name="auto"))
    real_run = AutoChannel._run

    def counting(self, name, g):
        calls.append((self._frame, name))
        return real_run(self, name, g)

    monkeypatch.setattr(AutoChannel, "_run", counting)
    for i in range(20):                                   # a lens cap, a blank wall
        ch.step(np.full((120, 160), 20 + (i % 3), np.uint8))
    per_frame = [sum(1 for f, _ in calls if f == i) for i in range(20)]
    full = len(ch.available())
    assert per_frame[1] == full                           # first: every rung
    assert max(per_frame[2:15]) <= 2                      # then the preferred channel and direct alignment
    assert per_frame[16] == full                          # and the whole ladder again after HOLD_FRAMES
