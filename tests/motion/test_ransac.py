import math

import numpy as np
import pytest

from steadyframe.motion import MODELS, ransac
from steadyframe.motion.ransac import adaptive_iterations

from ._synth import ORACLE_MARGIN, TOL, TRUTH, corner_error, make_pairs, oracle_error

NAMES = ["translation", "rigid", "similarity", "affine", "homography"]


def test_adaptive_iterations_formula():
    k = adaptive_iterations(0.5, 4, 0.99)
    assert k == pytest.approx(math.log(0.01) / math.log(1 - 0.5 ** 4))
    assert adaptive_iterations(1.0, 2, 0.99) == 1.0
    assert adaptive_iterations(0.0, 2, 0.99) == math.inf


@pytest.mark.parametrize("name", NAMES)
def test_ransac_recovers_with_noise_and_outliers(name):
    src, dst, truth = make_pairs(TRUTH[name], n=500, sigma=1.0, outliers=0.4, seed=1)
    model, inl = ransac(src, dst, MODELS.get(name), threshold=2.5, max_iterations=1000,
                        confidence=0.999, rng=np.random.default_rng(0))
    assert model, model
    assert isinstance(model, MODELS.get(name))
    err = corner_error(model.matrix, TRUTH[name])
    assert err < TOL[name]
    assert err < oracle_error(name, src, dst, truth) + ORACLE_MARGIN
    assert inl.shape == (500,)
    # nearly all inliers found, very few outliers accepted
    assert np.count_nonzero(inl & truth) > 0.85 * truth.sum()
    assert np.count_nonzero(inl & ~truth) < 0.03 * truth.sum()


def test_ransac_is_deterministic_with_seed():
    src, dst, _ = make_pairs(TRUTH["similarity"], seed=2)
    a = ransac(src, dst, MODELS.get("similarity"), threshold=2.0, rng=7)
    b = ransac(src, dst, MODELS.get("similarity"), threshold=2.0, rng=7)
    np.testing.assert_array_equal(a[0].matrix, b[0].matrix)
    np.testing.assert_array_equal(a[1], b[1])


def test_ransac_failures_do_not_raise():
    cls = MODELS.get("homography")
    m, inl = ransac(np.zeros((3, 2)), np.zeros((3, 2)), cls, threshold=2.0, rng=0)
    assert not m and "too few correspondences" in m.reason and inl.shape == (3,)
    m, inl = ransac(np.full((20, 2), np.nan), np.zeros((20, 2)), cls, threshold=2.0, rng=0)
    assert not m and not inl.any()
    same = np.tile([[5.0, 5.0]], (20, 1))
    m, _ = ransac(same, same, cls, threshold=2.0, rng=0, max_iterations=50)
    assert not m
    src, dst, _ = make_pairs(TRUTH["similarity"], n=100, outliers=0.8, seed=3)
    m, inl = ransac(src, dst, MODELS.get("similarity"), threshold=2.0, rng=0, min_inliers=50)
    assert not m and m.reason == f"too few inliers: {inl.sum()} < 50"


def test_ransac_ignores_nan_rows():
    src, dst, _ = make_pairs(TRUTH["rigid"], n=200, outliers=0.2, seed=4)
    src[:10] = np.nan
    m, inl = ransac(src, dst, MODELS.get("rigid"), threshold=2.5, rng=0)
    assert m and not inl[:10].any()
    assert corner_error(m.matrix, TRUTH["rigid"]) < 0.5
