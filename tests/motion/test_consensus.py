"""Moving-object rejection by spatially spread consensus, on synthetic pairs."""

from collections import deque

import numpy as np
import pytest

from steadyframe.config import FitConfig
from steadyframe.motion import MotionPrior, background_consensus, fit_motion, motion_prior, reject_moving
from steadyframe.motion.consensus import grid_shape

from ._synth import SIZE, apply, compose_similarity, corner_error

W, H = SIZE
CAMERA = compose_similarity(3.0, -2.0, np.deg2rad(0.6), 1.01)
V = np.array([4.0, 3.0])  # the object's speed relative to the background: 5 px/frame


def scene(box, n_bg=150, n_obj=300, cam=CAMERA, v=V, sigma=0.3, seed=0, n_out=0):
    """Background pairs spread outside ``box``, a denser object inside it moving by ``v``.

    Returns (src, dst, is_background); outliers (if any) are neither.
    """
    g = np.random.default_rng(seed)
    x0, y0, x1, y1 = box
    pts = g.uniform([0, 0], [W - 1, H - 1], (20 * n_bg, 2))
    inside = (pts[:, 0] >= x0) & (pts[:, 0] < x1) & (pts[:, 1] >= y0) & (pts[:, 1] < y1)
    bg = pts[~inside][:n_bg]
    assert len(bg) == n_bg
    obj = g.uniform([x0, y0], [x1, y1], (n_obj, 2))
    src = np.vstack([bg, obj])
    dst = apply(cam, src) + g.normal(0, sigma, src.shape)
    dst[n_bg:] += v
    is_bg = np.zeros(len(src), bool)
    is_bg[:n_bg] = True
    if n_out:
        o_src = g.uniform([0, 0], [W - 1, H - 1], (n_out, 2))
        o_dst = g.uniform([0, 0], [W - 1, H - 1], (n_out, 2))
        src, dst = np.vstack([src, o_src]), np.vstack([dst, o_dst])
        is_bg = np.concatenate([is_bg, np.zeros(n_out, bool)])
    return src.astype(np.float32), dst.astype(np.float32), is_bg


def test_object_with_most_features_is_rejected():
    # a compact object (16 % of the frame) carries 2/3 of the pairs
    src, dst, is_bg = scene((100, 100, 340, 300), seed=1, n_out=20)
    med = np.median(dst - src, axis=0)
    assert np.hypot(*(med - (apply(CAMERA, src) - src)[is_bg].mean(0))) > 3  # the median follows the object
    c = background_consensus(src, dst, 2.0, frame_size=SIZE, rng=0)
    assert c.mask[is_bg].mean() > 0.98
    assert not c.mask[~is_bg][:300].any()
    assert corner_error(c.matrix, CAMERA) < 0.2
    assert c.score > c.rival_score > 0 and c.evidence > 0
    # fit_motion's rejection uses it: plain least squares is exact again
    cfg = FitConfig(model="similarity", estimator="lstsq", reject_moving=2.0)
    fit = fit_motion(src, dst, cfg, frame_size=SIZE)
    assert fit and corner_error(fit.matrix, CAMERA) < 0.2
    assert fit.moving >= 300 and not fit.inliers[~is_bg].any()
    off = fit_motion(src, dst, FitConfig(model="similarity", estimator="ransac"), frame_size=SIZE)
    assert corner_error(off.matrix, CAMERA) > 3  # without rejection the object wins


@pytest.mark.parametrize("model", ["translation", "rigid", "similarity", "affine", "homography"])
def test_every_model(model):
    cam = {"translation": compose_similarity(3.0, -2.0, 0.0, 1.0),
           "rigid": compose_similarity(3.0, -2.0, np.deg2rad(0.6), 1.0)}.get(model, CAMERA)
    if model == "homography":
        cam = cam.copy()
        cam[2, :2] = [1e-5, -1e-5]
    src, dst, is_bg = scene((100, 100, 340, 300), cam=cam, seed=2)
    c = background_consensus(src, dst, 2.0, model=model, frame_size=SIZE, rng=1)
    assert c.mask[is_bg].mean() > 0.98 and not c.mask[~is_bg].any()
    assert corner_error(c.matrix, cam) < 0.3


def test_rotation_and_zoom_need_no_allowance():
    # the old median rule dropped pairs far from the centre under 2 deg and 3 % zoom
    cam = compose_similarity(6.5, -3.25, np.deg2rad(2.0), 1.03)
    g = np.random.default_rng(3)
    src = g.uniform(0, [W - 1, H - 1], (400, 2))
    dst = apply(cam, src) + g.normal(0, 0.3, src.shape)
    mask = reject_moving(src, dst, 1.5, frame_size=SIZE, rng=0)
    assert mask.all()


def test_prior_decides_between_motions_of_equal_spread():
    # the object covers half of the frame: spread cannot tell them apart
    src, dst, is_bg = scene((0, 0, 320, 480), n_bg=150, n_obj=150, seed=4)
    moved = CAMERA.copy()
    moved[:2, 2] += V
    for prior, want_bg in ((CAMERA, True), (moved, False)):
        c = background_consensus(src, dst, 2.0, prior=prior, frame_size=SIZE, rng=0)
        kept_bg = c.mask[is_bg].mean()
        assert (kept_bg > 0.98) if want_bg else (kept_bg < 0.02), (prior, kept_bg)


def test_motion_prior_keeps_the_background_as_the_object_grows():
    # An object approaching the camera covers 15 % and then 60 % of the frame
    # with ever more of the features; the camera shakes by more than the
    # object's relative speed, so the recent motion alone is no guide.
    g = np.random.default_rng(5)
    frames = 12
    recent = deque(maxlen=5)
    prior = MotionPrior(recent)
    with_prior, no_prior = [], []
    for t in range(frames):
        k = np.sqrt(0.15 + 0.45 * t / (frames - 1))  # share of the frame's width and height
        box = (20, 20, 20 + k * W, 20 + k * H)
        cam = compose_similarity(*g.normal(0, 3.0, 2), np.deg2rad(g.normal(0, 0.3)), 1.0)
        src, dst, is_bg = scene(box, n_bg=120, n_obj=int(150 + 250 * t / (frames - 1)), cam=cam, seed=10 + t)
        a = background_consensus(src, dst, 2.0, prior=prior, frame_size=SIZE, rng=t)
        b = background_consensus(src, dst, 2.0, frame_size=SIZE, rng=t)
        recent.append(a.matrix)
        with_prior.append(corner_error(a.matrix, cam))
        no_prior.append(corner_error(b.matrix, cam))
    assert max(with_prior) < 0.3
    assert max(no_prior) > 3  # by spread alone the grown object wins
    assert prior.relative is not None and prior.evidence > 0


def test_motion_prior_container():
    assert motion_prior(None) is None and motion_prior([]) is None
    ms = [compose_similarity(t, 0, 0, 1) for t in (1.0, 2.0, 10.0)]
    np.testing.assert_allclose(motion_prior(ms), compose_similarity(2.0, 0, 0, 1))
    assert motion_prior([np.full((3, 3), np.nan)]) is None
    own = MotionPrior()
    assert own.motion is None
    own.push(ms[0])
    np.testing.assert_allclose(own.motion, ms[0])
    own.relative, own.evidence = np.eye(3), 1.0
    own.reset()
    assert own.motion is None and own.relative is None and own.evidence == 0
    shared = deque([ms[1]])
    p = MotionPrior(shared)
    np.testing.assert_allclose(p.motion, ms[1])
    with pytest.raises(ValueError):
        p.push(ms[0])
    p.reset()
    assert len(shared) == 1  # the caller's motions are not ours to clear


def test_forgets_a_vanished_object():
    prior = MotionPrior()
    src, dst, _ = scene((100, 100, 340, 300), seed=6)
    background_consensus(src, dst, 2.0, prior=prior, frame_size=SIZE, rng=0)
    assert prior.relative is not None
    g = np.random.default_rng(7)
    for k in range(3):
        s = g.uniform(0, [W - 1, H - 1], (200, 2))
        c = background_consensus(s, apply(CAMERA, s), 2.0, prior=prior, frame_size=SIZE, rng=k)
        assert c.mask.all() and c.rival_score == 0
    assert prior.relative is None


def test_edge_cases():
    empty = np.zeros((0, 2))
    assert background_consensus(empty, empty, 2.0).mask.shape == (0,)
    s = np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0]])
    np.testing.assert_array_equal(reject_moving(s, s + 1, 5.0), [True, False, True])
    src, dst, _ = scene((100, 100, 340, 300), seed=8)
    off = background_consensus(src, dst, 0.0)
    assert off.mask.all() and off.matrix is None
    same = np.tile([[5.0, 5.0]], (30, 1))
    c = background_consensus(same, same, 2.0)  # no usable sample: decides nothing
    assert c.mask.all() and c.matrix is None
    with pytest.raises(ValueError):
        background_consensus(np.zeros((3, 2)), np.zeros((4, 2)), 2.0)
    a = background_consensus(src, dst, 2.0, rng=3)
    b = background_consensus(src, dst, 2.0, rng=3)
    np.testing.assert_array_equal(a.matrix, b.matrix)


def test_grid_follows_the_aspect():
    assert grid_shape((640, 480)) == (8, 6)
    cols, rows = grid_shape((1920, 1080))
    assert abs(cols * rows - 48) <= 6 and cols > rows
    assert grid_shape((1080, 1920))[::-1] == grid_shape((1920, 1080))


def _sparse_background_run(prior):
    """Background seen well for 3 frames, then in a few places only for 8 frames
    (fewer cells than the dense object covers); the camera's corner errors."""
    g = np.random.default_rng(11)
    box = (200, 100, 200 + 0.45 * W, 100 + 0.55 * H)
    errors = []
    for t in range(11):
        cam = compose_similarity(*g.normal(0, 3.0, 2), np.deg2rad(g.normal(0, 0.3)), 1.0)
        src, dst, _ = scene(box, n_bg=150 if t < 3 else 10, n_obj=300, cam=cam, seed=40 + t)
        c = background_consensus(src, dst, 2.0, prior=prior, frame_size=SIZE, rng=t)
        prior.recent.append(c.matrix)
        errors.append(corner_error(c.matrix, cam))
    return np.array(errors)


def test_where_the_object_was_keeps_the_background_when_it_is_seen_in_few_places(monkeypatch):
    import steadyframe.motion.consensus as consensus

    errors = _sparse_background_run(MotionPrior(deque(maxlen=5)))
    assert errors.max() < 0.5
    # without the object's remembered place, its larger spread wins within a few frames
    monkeypatch.setattr(consensus, "REGION_WEIGHT", 0.0)
    assert _sparse_background_run(MotionPrior(deque(maxlen=5))).max() > 3.0
