import math

import cv2
import numpy as np
import pytest
from metrics_helpers import warp_about_centre, window

from steadyframe.metrics import (MIN_MOTIONS, black_border_fraction, bundled_scores,
                                 crop_distortion, stability_score, valid_mask)
from steadyframe.types import InputError

SCALARS = ("cropping", "cropping_area", "distortion", "distortion_mean",
           "stability_translation", "stability_rotation", "stability_mean", "stability_min")


def _no_nan_scalars(res):
    for k in SCALARS:
        v = res[k]
        assert v is None or (isinstance(v, float) and math.isfinite(v)), (k, v)


# ------------------------------------------------------------------ formulas, no SIFT

def test_crop_distortion_formulas():
    shape = (240, 320)
    Z = np.diag([1.2, 1.2, 1.0])
    cs, ca, d = crop_distortion(Z, shape)
    assert cs == pytest.approx(1 / 1.2) and d == pytest.approx(1.0)
    R = np.array([[math.cos(0.3), -math.sin(0.3), 5], [math.sin(0.3), math.cos(0.3), -2], [0, 0, 1]])
    assert crop_distortion(2.0 * R, shape)[2] == pytest.approx(1.0)  # similarity, any H scale
    cs, ca, d = crop_distortion(np.diag([1.0, 0.8, 1.0]), shape)
    assert d == pytest.approx(0.8) and cs == pytest.approx(1 / math.sqrt(0.8))
    # translation by 16 px: centred rectangle loses 2 x 16 px of width
    T = np.eye(3)
    T[0, 2] = 16
    assert crop_distortion(T, shape)[1] == pytest.approx(((320 - 32) / 320) ** 2)
    assert crop_distortion(np.eye(3), shape) == pytest.approx((1.0, 1.0, 1.0))
    with pytest.raises(InputError, match="degenerate"):
        crop_distortion(np.diag([1.0, -1.0, 1.0]), shape)


def test_stability_score_known_signals():
    n = np.arange(40)
    assert stability_score(np.sin(2 * np.pi * 3 * n / 40)) == pytest.approx(1.0)
    assert stability_score((-1.0) ** n) == pytest.approx(0.0, abs=1e-12)
    assert stability_score(np.sin(2 * np.pi * 12 * n / 40)) == pytest.approx(0.0, abs=1e-12)
    # energies of columns add: half the energy in the band
    two = np.column_stack([np.sin(2 * np.pi * 2 * n / 40), np.sin(2 * np.pi * 15 * n / 40)])
    assert stability_score(two) == pytest.approx(0.5)
    white = np.random.default_rng(0).normal(size=(4000,))
    assert stability_score(white) < 0.01
    assert stability_score(np.zeros(20) + 3.0) == 1.0  # no variation at all
    assert stability_score(1e-3 * (-1.0) ** n, still=0.01) == 1.0
    with pytest.raises(InputError, match="at least 12"):
        stability_score(np.zeros(MIN_MOTIONS - 1))


def test_black_border_fraction():
    f = np.full((50, 100, 3), 120, np.uint8)
    assert black_border_fraction(f) == 0.0
    f[:, :10] = 3
    f[20:25, 40:45] = 0  # a black object inside the picture is content
    assert black_border_fraction(f) == pytest.approx(0.1)
    assert valid_mask(f)[22, 42]
    assert black_border_fraction(np.zeros((8, 8), np.uint8)) == 1.0


# ------------------------------------------------------------------ full evaluator

@pytest.fixture(scope="module")
def still(big_photo):
    return [window(big_photo) for _ in range(3)]


def test_zoom_cropping(still):
    stab = [warp_about_centre(f, 1.2 * np.eye(2)) for f in still]
    r = bundled_scores(still, stab)
    _no_nan_scalars(r)
    assert r["cropping"] == pytest.approx(1 / 1.2, abs=0.01)
    assert r["cropping_area"] == pytest.approx(1.0, abs=1e-6)  # zoom-in leaves no border
    assert r["distortion"] == pytest.approx(1.0, abs=0.01)
    assert r["per_frame"]["ok"].all() and r["per_frame"]["cropping"].shape == (3,)
    # 3 frames are too few for the stability spectrum: None + flag, not NaN
    assert r["stability_mean"] is None and r["stability_min"] is None
    assert any("stability undefined" in f for f in r["flags"])
    # features on downscaled frames: same scores up to noise
    r2 = bundled_scores(still, stab, max_side=160)
    assert r2["cropping"] == pytest.approx(1 / 1.2, abs=0.01)


def test_anisotropic_distortion(still):
    stab = [warp_about_centre(f, np.diag([1.0, 0.8])) for f in still]
    r = bundled_scores(still, stab)
    assert r["distortion"] == pytest.approx(0.8, abs=0.01)
    assert r["cropping"] == pytest.approx(1 / math.sqrt(0.8), abs=0.01)
    assert r["cropping_area"] == pytest.approx(0.64, abs=0.02)


def test_translation_border_cropping_area(still):
    M = np.float32([[1, 0, 12], [0, 1, 0]])
    stab = [cv2.warpAffine(f, M, (240, 240)) for f in still]
    r = bundled_scores(still, stab)
    assert r["cropping"] == pytest.approx(1.0, abs=0.01)
    assert r["cropping_area"] == pytest.approx(((240 - 24) / 240) ** 2, abs=0.01)


def test_stability_static_vs_shake(big_photo):
    n = 16
    static = [window(big_photo) for _ in range(n)]
    r = bundled_scores(static, static)
    _no_nan_scalars(r)
    assert r["stability_mean"] == pytest.approx(1.0, abs=1e-6)
    assert r["stability_min"] == pytest.approx(1.0, abs=1e-6)
    assert r["cropping"] == pytest.approx(1.0, abs=1e-3)

    smooth = [window(big_photo, dx=6 * math.sin(2 * math.pi * i / n)) for i in range(n)]
    rs = bundled_scores(smooth, smooth)
    assert rs["stability_translation"] > 0.9

    rng = np.random.default_rng(0)
    # vibration: the offset flips sign every frame (random amplitude)
    sign = [(-1.0) ** i for i in range(n)]
    shaky = [window(big_photo, dx=s * rng.uniform(2, 4), dy=s * rng.uniform(1, 3),
                    angle_deg=s * rng.uniform(0.5, 1.5)) for s in sign]
    rh = bundled_scores(shaky, shaky)
    _no_nan_scalars(rh)
    assert rh["stability_translation"] < 0.3
    assert rh["stability_rotation"] < 0.3
    assert rh["stability_min"] == min(rh["stability_translation"], rh["stability_rotation"])
    assert rh["stability_mean"] < r["stability_mean"] - 0.3
    assert rh["per_pair"]["ok"].all() and rh["per_pair"]["tx"].shape == (n - 1,)


def test_textureless_frames_are_flagged_not_nan():
    flat = [np.full((120, 160, 3), 90, np.uint8)] * 5
    r = bundled_scores(flat, flat)
    _no_nan_scalars(r)
    assert all(r[k] is None for k in SCALARS)
    assert any("no original->stabilized homography in 5 of 5 frames" in f and
               "no features: 5" in f for f in r["flags"])
    assert not r["per_frame"]["ok"].any()
    assert np.isnan(r["per_frame"]["cropping"]).all()


def test_partly_textureless(still):
    flat = np.full_like(still[0], 90)
    orig = [still[0], flat, still[2]]
    r = bundled_scores(orig, orig)
    assert r["cropping"] == pytest.approx(1.0, abs=1e-3)
    assert list(r["per_frame"]["ok"]) == [True, False, True]
    assert any("in 1 of 3 frames" in f for f in r["flags"])


def test_bundled_bad_inputs(still):
    with pytest.raises(InputError, match="needs at least 2 frames"):
        bundled_scores(still[:1], still[:1])
    with pytest.raises(InputError, match="differ in length"):
        bundled_scores(still, still[:2])
    with pytest.raises(InputError, match="differ in size"):
        bundled_scores(still, [f[:200] for f in still])
