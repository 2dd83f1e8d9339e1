"""MotionAnalyzer: every channel with every model recovers known motion; hard frames fall back."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from steadyframe.analysis import MotionAnalyzer
from steadyframe.bench.photos import load_photo
from steadyframe.config import build_config
from steadyframe.types import FitStatus

W, H = 640, 360
CHANNELS = ["klt", "orb", "sift", "akaze"]
MODELS = ["translation", "rigid", "similarity", "affine", "homography"]


@pytest.fixture(scope="module")
def photo():
    img = load_photo("astronaut")
    img = cv2.resize(img, (900, 900), interpolation=cv2.INTER_CUBIC)
    return img[200:200 + H, 130:130 + W].copy()


def _truth(model: str) -> np.ndarray:
    c = np.array([(W - 1) / 2, (H - 1) / 2])
    T, Ti = np.eye(3), np.eye(3)
    T[:2, 2], Ti[:2, 2] = c, -c
    a = np.deg2rad(0.8)
    s = {"similarity": 1.01, "affine": 1.01, "homography": 1.01}.get(model, 1.0)
    M = np.array([[s * np.cos(a), -s * np.sin(a), 0], [s * np.sin(a), s * np.cos(a), 0], [0, 0, 1]])
    if model == "translation":
        M = np.eye(3)
    if model == "affine":
        M[:2, :2] = M[:2, :2] @ np.array([[1.0, 0.01], [0.0, 0.995]])
    if model == "homography":
        M[2, :2] = [2e-5, -1e-5]
    M = T @ M @ Ti
    M[:2, 2] += [3.25, -2.5]
    return M


def _corner_error(est, truth):
    pts = np.array([[0, 0, 1], [W - 1, 0, 1], [0, H - 1, 1], [W - 1, H - 1, 1]], float).T
    a, b = est @ pts, truth @ pts
    return float(np.abs(a[:2] / a[2] - b[:2] / b[2]).max())


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("channel", CHANNELS)
def test_channel_and_model_recover_known_motion(photo, channel, model):
    truth = _truth(model)
    warp = cv2.warpPerspective if model == "homography" else (lambda i, m, s, **k: cv2.warpAffine(i, m[:2], s, **k))
    moved = warp(photo, truth, (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    cfg = build_config(channel=channel, model=model, scale=1.0, denoise="none")
    an = MotionAnalyzer(cfg, W, H)
    assert an.analyze(photo, 0).status == FitStatus.FIRST
    rep = an.analyze(moved, 1)
    assert rep.status == FitStatus.OK, rep.reason
    err = _corner_error(rep.motion, truth)
    # measured on this photo (max corner error): 0.01-0.06 px for every pair but
    # akaze + homography (0.13 px: 8 parameters from AKAZE's coarser keypoints)
    tol = 0.15 if (channel, model) == ("akaze", "homography") else 0.1
    assert err < tol, (channel, model, err)


def test_default_analysis_scale_still_subpixel(photo):
    truth = _truth("similarity")
    moved = cv2.warpAffine(photo, truth[:2], (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    an = MotionAnalyzer(build_config(), W, H)
    an.analyze(photo, 0)
    rep = an.analyze(moved, 1)
    assert an.scale < 1.0
    assert _corner_error(rep.motion, truth) < 0.1


@pytest.mark.parametrize("hard", ["black", "uniform", "blurred", "cut", "noise"])
@pytest.mark.parametrize("channel", CHANNELS)
def test_hard_frames_fall_back_without_crashing(photo, hard, channel):
    if hard == "black":
        bad = np.zeros_like(photo)
    elif hard == "uniform":
        bad = np.full_like(photo, 128)
    elif hard == "blurred":
        bad = cv2.GaussianBlur(photo, (0, 0), 25)
    elif hard == "noise":
        bad = np.random.default_rng(0).integers(0, 255, photo.shape, dtype=np.uint8)
    else:
        other = load_photo("coffee")
        bad = cv2.resize(other, (W, H))
    an = MotionAnalyzer(build_config(channel=channel), W, H)
    shifted = np.roll(photo, 2, axis=1)
    reps = [an.analyze(f, i) for i, f in enumerate([photo, shifted, bad, photo, shifted])]
    for r in reps:
        assert np.all(np.isfinite(r.motion))
    assert reps[1].status == FitStatus.OK
    if hard in ("black", "uniform"):
        assert reps[2].status in (FitStatus.PREDICTED, FitStatus.IDENTITY)
        assert reps[2].reason
    if hard in ("black", "uniform", "cut", "noise"):
        # no wild jump is accepted into the trajectory
        shift = np.hypot(*reps[2].motion[:2, 2])
        assert reps[2].fell_back or shift < 50
    assert reps[4].status == FitStatus.OK


def test_blank_noisy_wall_never_yields_wild_motion():
    """A featureless wall with sensor noise and vignetting (like the white-walls phone clip):
    nothing may be 'aligned' into a zoom or a jump."""
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[0:H, 0:W]
    vignette = 1.0 - 0.25 * (((xx - W / 2) / W) ** 2 + ((yy - H / 2) / H) ** 2)
    an = MotionAnalyzer(build_config(), W, H)
    for i in range(8):
        img = np.clip(150 * vignette + rng.normal(0, 4, (H, W)), 0, 255).astype(np.uint8)
        rep = an.analyze(np.dstack([img] * 3), i)
        if i:
            # the wall does not move: whatever the status, the motion is (near) identity
            assert abs(np.linalg.det(rep.motion[:2, :2]) - 1) < 0.01, (i, rep.status, rep.motion)
            assert np.hypot(*rep.motion[:2, 2]) < 1.0, (i, rep.status, rep.motion)


def _pan(photo, xs, faint_from=None):
    """Frames of ``photo`` seen through a window moved to each x in ``xs`` (px); from index
    ``faint_from`` on, a faint, blurred and noisy version (features give up there)."""
    rng = np.random.default_rng(3)
    big = cv2.resize(photo, (W + 200, H + 100))
    out = []
    for i, x in enumerate(xs):
        img = big[50:50 + H, 100 + x:100 + x + W].astype(np.float32)
        if faint_from is not None and i >= faint_from:
            g = cv2.GaussianBlur(img, (0, 0), 6.0)
            img = 128 + (g - g.mean()) * 0.08 + rng.normal(0, 2, img.shape)
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


def test_a_fallback_keeps_the_camera_motion_where_direct_alignment_explains_no_more():
    """Panning 4 px a frame onto a faint, featureless stretch: on the frame where the picture
    changes character, direct alignment can only guess; the motion the camera was making is kept."""
    an = MotionAnalyzer(build_config(), W, H)
    reps = [an.analyze(f, i) for i, f in enumerate(_pan(load_photo("astronaut"), [4 * i for i in range(8)], 6))]
    assert all(r.status == FitStatus.OK for r in reps[1:6])
    r = reps[6]
    assert r.fell_back and r.status == FitStatus.PREDICTED, (r.status, r.reason)
    assert "no better than the predicted motion" in r.reason
    np.testing.assert_allclose(r.motion[:2, 2], [-4.0, 0.0], atol=0.5)


def test_direct_alignment_still_wins_where_it_explains_the_frame_better():
    """Every fit refused (an absurd inlier count), so each frame falls back: a sudden 12 px jolt
    after a steady 4 px pan is found by direct alignment, not replaced by the 4 px prediction."""
    an = MotionAnalyzer(build_config(min_inliers=5000), W, H)
    xs = [4 * i for i in range(7)] + [24 + 12]
    reps = [an.analyze(f, i) for i, f in enumerate(_pan(load_photo("astronaut"), xs))]
    r = reps[-1]
    assert r.status == FitStatus.DIRECT, (r.status, r.reason)
    np.testing.assert_allclose(r.motion[:2, 2], [-12.0, 0.0], atol=0.3)
