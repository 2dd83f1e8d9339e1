"""Feature channels recover a known warp of a real photograph."""

import types

import cv2
import numpy as np
import pytest
from skimage import data

import steadyframe.features.akaze as akaze_mod
from steadyframe.config import ChannelConfig
from steadyframe.features import CHANNELS, Channel, make_channel
from steadyframe.keypoints import cell_index
from steadyframe.types import Correspondences, Features, OptionError

W, H = 480, 270
NAMES = ["orb", "sift", "akaze", "klt"]


@pytest.fixture(scope="module")
def photo():
    """A 480x270 gray analysis frame of skimage's astronaut photograph."""
    g = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY)[112:400]
    return cv2.resize(g, (W, H), interpolation=cv2.INTER_AREA)


def _known_warp():
    m = cv2.getRotationMatrix2D(((W - 1) / 2, (H - 1) / 2), 1.5, 1.0)
    m[:, 2] += (3.25, -2.5)
    return m


@pytest.fixture(scope="module")
def warped(photo):
    return cv2.warpAffine(photo, _known_warp(), (W, H), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT101)


def _corner_error(a, m):
    corners = np.array([[0, 0], [W - 1, 0], [W - 1, H - 1], [0, H - 1]], np.float64)
    est = corners @ a[:, :2].T + a[:, 2]
    true = corners @ m[:, :2].T + m[:, 2]
    return float(np.linalg.norm(est - true, axis=1).mean())


# Mean corner error (px) reached on this photo, default ChannelConfig per channel
# (OpenCV 5.1, grid spread): orb 0.050, sift 0.055, akaze 0.030, klt 0.038.
# Bound 0.08 px leaves a margin; target was "well under 0.1".
ACCURACY_BOUND = 0.08


@pytest.mark.parametrize("name", NAMES)
def test_recovers_known_affine(name, photo, warped):
    ch = make_channel(ChannelConfig(name=name))
    assert isinstance(ch, Channel) and ch.name == name
    c = ch.pair(photo, warped)
    assert isinstance(c, Correspondences)
    assert len(c) >= 100 and c.n_keypoints >= len(c)
    assert c.src.dtype == np.float32 and c.distance.shape == (len(c),)
    a, inliers = cv2.estimateAffine2D(c.src, c.dst, method=cv2.RANSAC, ransacReprojThreshold=1.0)
    assert a is not None and inliers.sum() >= 0.5 * len(c)
    err = _corner_error(a, _known_warp())
    print(f"{name}: {len(c)} correspondences, corner error {err:.4f} px")
    assert err < ACCURACY_BOUND


@pytest.mark.parametrize("name,spread,matcher", [
    ("orb", "anms", "flann"), ("sift", "grid", "flann"), ("akaze", "anms", "bf"),
    ("orb", "none", "bf"), ("klt", "anms", "bf"),
])
def test_variants_recover_known_affine(name, spread, matcher, photo, warped):
    cfg = ChannelConfig(name=name, spread=spread, matcher=matcher, mutual=True)
    c = make_channel(cfg).pair(photo, warped)
    a, _ = cv2.estimateAffine2D(c.src, c.dst, method=cv2.RANSAC, ransacReprojThreshold=1.0)
    assert len(c) >= 50 and _corner_error(a, _known_warp()) < 0.1


@pytest.mark.parametrize("name", NAMES)
def test_stream_semantics(name, photo, warped):
    ch = make_channel(ChannelConfig(name=name))
    first = ch.step(photo)
    assert len(first) == 0 and first.n_keypoints > 0
    c1 = ch.step(warped)
    c2 = ch.step(photo)                                  # and back: inverse motion
    assert len(c1) > 50 and len(c2) > 50
    d1 = np.median(c1.dst - c1.src, axis=0)
    d2 = np.median(c2.dst - c2.src, axis=0)
    assert np.allclose(d1, -d2, atol=0.5)
    assert abs(d1[0] - 3.25) < 3 and abs(d1[1] + 2.5) < 3
    ch.reset()
    assert len(ch.step(warped)) == 0


@pytest.mark.parametrize("name", NAMES)
def test_uniform_and_black_frames(name, photo):
    ch = make_channel(ChannelConfig(name=name))
    black = np.zeros((H, W), np.uint8)
    grey = np.full((H, W), 128, np.uint8)
    for frame in (black, grey, photo, black, photo, grey, grey):
        c = ch.step(frame)
        assert isinstance(c, Correspondences)
        if frame is not photo:
            assert len(c) == 0
    assert len(ch.pair(black, black)) == 0
    assert len(ch.pair(photo, black)) == 0
    assert len(ch.pair(black, photo)) == 0
    tiny = np.random.default_rng(0).integers(0, 255, (12, 9), dtype=np.uint8)
    assert len(ch.pair(tiny, tiny)) == 0
    # a frame of another size restarts the stream
    ch.reset()
    ch.step(photo)
    assert len(ch.step(np.ascontiguousarray(photo[:200, :300]))) == 0


@pytest.mark.parametrize("name", ["orb", "sift", "akaze"])
def test_detect_features(name, photo):
    f = make_channel(ChannelConfig(name=name, max_keypoints=300)).detect(photo)
    assert isinstance(f, Features) and 0 < len(f) <= 300
    assert f.xy.shape == (len(f), 2) and f.scores.shape == (len(f),)
    assert f.descriptors.shape[0] == len(f)
    assert f.binary == (name != "sift")
    e = make_channel(ChannelConfig(name=name)).detect(np.zeros((H, W), np.uint8))
    assert len(e) == 0 and e.descriptors is not None


def test_grid_spread_spreads(photo):
    """One textured corner: grid spread covers more of the frame than plain top-k."""
    frame = np.full((H, W), 120, np.uint8)
    # faint texture everywhere, the photo itself in the top-left corner
    frame = cv2.addWeighted(frame, 0.85, photo, 0.15, 0)
    frame[: H // 2, : W // 2] = photo[: H // 2, : W // 2]
    grid = (8, 6)
    for name in ("orb", "akaze", "sift", "klt"):
        cov = {}
        for spread in ("none", "grid", "anms"):
            cfg = ChannelConfig(name=name, spread=spread, max_keypoints=60, quality=0.001)
            ch = make_channel(cfg)
            if name == "klt":
                ch.step(frame)
                xy = ch._pts
            else:
                xy = ch.detect(frame).xy
            cov[spread] = len(np.unique(cell_index(xy, (W, H), grid)))
        assert cov["grid"] > cov["none"], (name, cov)
        assert cov["anms"] > cov["none"], (name, cov)


def test_unknown_channel_lists_names():
    with pytest.raises(OptionError) as exc:
        make_channel(ChannelConfig(name="nope"))
    for n in NAMES:
        assert n in str(exc.value)
    assert set(NAMES) <= set(CHANNELS.names())


def test_akaze_name_compat(monkeypatch):
    made = []

    def fake():
        made.append(1)
        return object()

    # OpenCV 4.x: cv2.AKAZE_create
    monkeypatch.setattr(akaze_mod.cv2, "AKAZE_create", fake, raising=False)
    assert akaze_mod.akaze_factory() is fake
    # OpenCV 5.x: only cv2.xfeatures2d.AKAZE_create
    monkeypatch.delattr(akaze_mod.cv2, "AKAZE_create")
    monkeypatch.setattr(akaze_mod.cv2, "xfeatures2d", types.SimpleNamespace(AKAZE_create=fake),
                        raising=False)
    assert akaze_mod.akaze_factory() is fake
    # neither: a clear option error
    monkeypatch.setattr(akaze_mod.cv2, "xfeatures2d", types.SimpleNamespace())
    with pytest.raises(OptionError, match="AKAZE"):
        akaze_mod.akaze_factory()


def test_klt_redetects_and_respects_limits(photo, warped):
    cfg = ChannelConfig(name="klt", max_keypoints=120, klt_min_tracks=100)
    ch = make_channel(cfg)
    first = ch.step(photo)
    assert 0 < first.n_keypoints <= 120
    c = ch.step(warped)
    assert c.n_keypoints <= 120
    assert np.all(c.distance <= cfg.klt_fb_threshold)
    # a frame that matches nothing: all tracks fail, corners are re-detected
    shuffled = np.ascontiguousarray(np.random.default_rng(1).permutation(photo.ravel()).reshape(H, W))
    c = ch.step(shuffled)
    # The warm-started backward pass lets ~20% of tracks into pure noise pass
    # the FB check (RANSAC downstream rejects them); most tracks are lost.
    assert len(c) < 0.3 * first.n_keypoints
    assert c.n_keypoints > len(c)                        # re-detected on the new frame
    c = ch.step(shuffled)
    assert len(c) > 0.5 * c.n_keypoints
