import math

import cv2
import numpy as np
import pytest

from steadyframe.motion import align_direct, compose_similarity
from steadyframe.types import OptionError

from ._synth import corner_error

skdata = pytest.importorskip("skimage.data")


@pytest.fixture(scope="module")
def astro():
    return cv2.cvtColor(skdata.astronaut(), cv2.COLOR_RGB2GRAY)


def _about_centre(angle_deg, tx, ty, shape):
    h, w = shape
    c = np.array([[1, 0, (w - 1) / 2], [0, 1, (h - 1) / 2], [0, 0, 1.0]])
    R = c @ compose_similarity(0, 0, math.radians(angle_deg), 1.0) @ np.linalg.inv(c)
    R[:2, 2] += (tx, ty)
    return R


def _warp(img, M):
    """Current frame whose pixel at M @ x shows the previous frame's pixel x."""
    h, w = img.shape
    return cv2.warpAffine(img, M[:2], (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _err(fit, M, shape):
    h, w = shape
    return corner_error(fit.matrix, M, size=(w, h))


@pytest.mark.parametrize("model", ["translation", "rigid", "similarity", "affine", "homography"])
def test_recovers_known_shift(astro, model):
    M = compose_similarity(3.4, -2.1, 0.0, 1.0)
    fit = align_direct(astro, _warp(astro, M), model)
    assert fit, fit.reason
    assert fit.inliers.shape == (0,)
    assert fit.matrix.shape == (3, 3) and fit.matrix.dtype == np.float64
    assert _err(fit, M, astro.shape) < 0.1


@pytest.mark.parametrize("model", ["rigid", "similarity", "affine", "homography"])
def test_recovers_small_rotation(astro, model):
    M = _about_centre(1.0, 3.4, -2.1, astro.shape)
    fit = align_direct(astro, _warp(astro, M), model)
    assert fit, fit.reason
    assert _err(fit, M, astro.shape) < 0.1


def test_convention_maps_previous_points_to_current(astro):
    # a bright dot at (100, 200) in prev moves to (106, 197) in the current frame
    M = compose_similarity(6.0, -3.0, 0.0, 1.0)
    fit = align_direct(astro, _warp(astro, M), "translation")
    assert fit.matrix[0, 2] == pytest.approx(6.0, abs=0.1)
    assert fit.matrix[1, 2] == pytest.approx(-3.0, abs=0.1)
    p = fit.matrix @ [100.0, 200.0, 1.0]
    assert p[:2] == pytest.approx([106.0, 197.0], abs=0.1)
    # warping the current frame back with the inverse reproduces the previous one
    cur = _warp(astro, M)
    back = cv2.warpAffine(cur, fit.matrix[:2], cur.shape[::-1], flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)
    inner = (slice(20, -20), slice(20, -20))
    assert np.abs(back[inner].astype(float) - astro[inner]).mean() < 3.0


def test_uniform_image_fails_cleanly():
    flat = np.full((120, 160), 90, np.uint8)
    fit = align_direct(flat, flat, "similarity")
    assert not fit and "uniform" in fit.reason and fit.inliers.shape == (0,)


def test_unrelated_images_fail_or_low_correlation():
    g = np.random.default_rng(0)
    a = g.integers(0, 255, (120, 160)).astype(np.uint8)
    b = g.integers(0, 255, (120, 160)).astype(np.uint8)
    fit = align_direct(a, b, "homography")
    assert not fit and fit.reason


def test_bad_inputs():
    a = np.zeros((50, 60), np.uint8)
    assert not align_direct(a, np.zeros((50, 61), np.uint8), "rigid")
    assert not align_direct(np.zeros(10), np.zeros(10), "rigid")
    with pytest.raises(OptionError):
        align_direct(a, a, "nope")
