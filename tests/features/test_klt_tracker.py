"""The KLT channel's public tracker: seed points, track them, never re-detect."""

import cv2
import numpy as np
import pytest
from skimage import data

from steadyframe.config import ChannelConfig
from steadyframe.features.klt import KltChannel

W, H = 320, 240
SHIFT = (2.25, -1.5)


@pytest.fixture(scope="module")
def frames():
    g = cv2.resize(cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY), (W, H), interpolation=cv2.INTER_AREA)
    m = np.float64([[1, 0, SHIFT[0]], [0, 1, SHIFT[1]]])
    return g, cv2.warpAffine(g, m, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)


def _corners(g, n=60):
    return cv2.goodFeaturesToTrack(g, n, 0.01, 10, blockSize=3).reshape(-1, 2)


def test_seeded_points_follow_a_known_shift(frames):
    a, b = frames
    klt = KltChannel(ChannelConfig(name="klt"))
    assert not klt.ready(a)
    pts = _corners(a)
    klt.seed(a, pts)
    assert klt.ready(b) and np.array_equal(klt.points, pts.astype(np.float32))
    c = klt.track(b)
    assert len(c) >= 0.8 * len(pts) and c.n_keypoints == len(c)
    np.testing.assert_allclose(np.median(c.dst - c.src, axis=0), SHIFT, atol=0.05)
    # the survivors are the current points; nothing new was detected
    assert np.array_equal(klt.points, c.dst)
    # the seeded points' own positions are the sources
    assert {tuple(p) for p in c.src} <= {tuple(p) for p in pts.astype(np.float32)}


def test_track_never_redetects_and_step_does(frames):
    a, b = frames
    cfg = ChannelConfig(name="klt", klt_min_tracks=150)
    few = _corners(a, 10)
    klt = KltChannel(cfg)
    klt.seed(a, few)
    klt.track(b)
    assert 0 < len(klt.points) <= 10
    stepper = KltChannel(cfg)
    stepper.seed(a, few)
    c = stepper.step(b)          # under klt_min_tracks: the channel tops up with new corners
    assert len(c) <= 10 and c.n_keypoints > 100 and len(stepper.points) == c.n_keypoints


def test_track_needs_a_seed_of_the_same_size(frames):
    a, _ = frames
    klt = KltChannel()
    with pytest.raises(ValueError, match="seed"):
        klt.track(a)
    klt.seed(a, _corners(a))
    assert not klt.ready(a[:100, :100])
    with pytest.raises(ValueError):
        klt.track(np.ascontiguousarray(a[:100, :100]))
    klt.seed(a, np.zeros((0, 2), np.float32))
    assert len(klt.track(a)) == 0 and len(klt.points) == 0
