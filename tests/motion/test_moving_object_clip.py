"""Moving-object rejection on a rendered clip with a known camera path.

A low-contrast textured background moves by a shaky camera path; a
high-contrast textured object covering 30 % of the frame moves over it at
5 px/frame relative to the background and carries most of the tracked
features.  The camera motion estimated with rejection must follow the
background as closely as on the same clip without the object.
"""

from collections import deque

import cv2
import numpy as np
import pytest

from steadyframe.config import ChannelConfig, FitConfig
from steadyframe.features import make_channel
from steadyframe.motion import MotionPrior, compose_similarity, fit_motion

from ._synth import corner_error

W, H = 320, 240
FRAMES = 24
OBJECT = (176, 132)   # 30 % of the frame
SPEED = (4, 3)        # px/frame relative to the background: 5 px/frame


def _texture(shape, sigma, lo, hi, seed):
    g = np.random.default_rng(seed)
    t = cv2.GaussianBlur(g.uniform(0, 1, shape).astype(np.float32), (0, 0), sigma)
    t = (t - t.min()) / (t.max() - t.min())
    return (lo + (hi - lo) * t).astype(np.float32)


def render(with_object: bool, seed: int = 0, speeds=None):
    """(frames, true frame-to-frame motions: None for the first frame).

    ``speeds``: the object's (x, y) step relative to the background before
    each frame (default :data:`SPEED` throughout)."""
    g = np.random.default_rng(seed)
    margin = 80
    world = _texture((H + 2 * margin, W + 2 * margin), 2.0, 90, 150, seed + 1)
    patch = _texture(OBJECT[::-1], 1.2, 20, 235, seed + 2)
    frames, cams = [], []
    steps = np.array([SPEED] * FRAMES if speeds is None else speeds, float)
    steps[0] = 0.0
    pos = np.cumsum(steps, axis=0)
    for t in range(FRAMES):
        # a slow pan with shake larger than half the object's relative speed
        tx = -margin + 1.0 * t + g.normal(0, 2.0)
        ty = -margin + 0.5 * t + g.normal(0, 2.0)
        cam = compose_similarity(tx, ty, np.deg2rad(g.normal(0, 0.3)), 1.0)
        w = world.copy()
        ox, oy = margin + 40 + int(round(pos[t, 0])), margin + 30 + int(round(pos[t, 1]))
        if with_object:
            w[oy:oy + OBJECT[1], ox:ox + OBJECT[0]] = patch
        f = cv2.warpAffine(w, cam[:2], (W, H), flags=cv2.INTER_LINEAR)
        f = f + g.normal(0, 1.0, f.shape)
        frames.append(np.clip(f, 0, 255).astype(np.uint8))
        cams.append(cam)
    truth = [None] + [cams[t] @ np.linalg.inv(cams[t - 1]) for t in range(1, FRAMES)]
    return frames, truth


def estimate(frames, truth, reject: float, *, use_prior: bool = True):
    """Per-frame corner errors (px) of the fit, and the background's share of the pairs."""
    ch = make_channel(ChannelConfig(name="klt"))
    recent = deque(maxlen=5)
    prior = MotionPrior(recent) if use_prior else None
    cfg = FitConfig(model="similarity", reject_moving=reject)
    rng = np.random.default_rng(0)
    errors, bg_share = [], []
    for i, frame in enumerate(frames):
        corr = ch.step(frame)
        if i == 0:
            continue
        M = truth[i]
        pred = corr.src @ M[:2, :2].T + M[:2, 2]
        bg_share.append(float(np.mean(np.hypot(*(pred - corr.dst).T) < 1.0)))
        fit = fit_motion(corr.src, corr.dst, cfg, rng=rng, frame_size=(W, H), prior=prior)
        assert fit, fit.reason
        recent.append(fit.matrix)
        errors.append(corner_error(fit.matrix, M, (W, H)))
    return np.array(errors), np.array(bg_share)


@pytest.fixture(scope="module")
def clips():
    return render(True), render(False)


def test_clip_is_the_hard_case(clips):
    (frames, truth), _ = clips
    err, bg_share = estimate(frames, truth, 0.0)
    assert bg_share.max() < 0.5  # the object carries most of the features in every frame
    assert np.median(err) > 4.0  # without rejection the fit follows the object


def test_rejection_follows_the_background(clips):
    (frames, truth), (clean, clean_truth) = clips
    err, _ = estimate(frames, truth, 2.0)
    ref, _ = estimate(clean, clean_truth, 2.0)
    off, _ = estimate(clean, clean_truth, 0.0)
    assert err.max() < 0.3
    assert err.mean() <= ref.mean() + 0.02
    assert ref.mean() <= off.mean() + 0.02  # rejection costs nothing on a clip without objects


def test_spread_alone_is_not_enough_here(clips):
    # late in the clip the background is seen in few places: the camera's
    # recent motion and the object's remembered relative motion are needed
    (frames, truth), _ = clips
    err, _ = estimate(frames, truth, 2.0, use_prior=False)
    assert err.max() > 3.0


def test_an_object_slowing_below_the_threshold_stays_rejected():
    """Tracked at 5 px/frame, the object slows down to 1.4 px/frame, inside the
    2 px threshold: the fit must not drift towards it."""
    slow = np.clip(1.0 - np.arange(FRAMES) / 10.0, 0.28, 1.0)  # 5 px/frame down to 1.4 at frame 8
    frames, truth = render(True, speeds=slow[:, None] * np.array(SPEED, float))
    err, bg_share = estimate(frames, truth, 2.0)
    assert bg_share[:6].max() < 0.5  # (later the slow object's pairs pass for background)
    assert err.max() < 0.3
