import numpy as np
import pytest

from steadyframe.motion import MODELS, ransac
from steadyframe.motion.acontrario import acontrario, log_nfa_curve

from ._synth import SIZE, TRUTH, corner_error, make_pairs, oracle_error

MODELS_AC = ["translation", "rigid", "similarity", "affine", "homography"]


@pytest.mark.parametrize("name", MODELS_AC)
def test_finds_model_sigma_half(name):
    src, dst, truth = make_pairs(TRUTH[name], n=500, sigma=0.5, outliers=0.4, seed=11)
    res = acontrario(src, dst, MODELS.get(name), max_iterations=1000, confidence=0.999,
                     rng=0, frame_size=SIZE)
    assert res.model, res.model
    assert res.log_nfa < 0
    assert corner_error(res.model.matrix, TRUTH[name]) < 0.3
    assert np.count_nonzero(res.inliers & truth) > 0.9 * truth.sum()
    assert np.count_nonzero(res.inliers & ~truth) < 0.05 * truth.sum()


@pytest.mark.parametrize("name", ["similarity", "homography"])
def test_finds_model_sigma_three_where_fixed_threshold_fails(name):
    src, dst, truth = make_pairs(TRUTH[name], n=500, sigma=3.0, outliers=0.4, seed=12)
    cls = MODELS.get(name)
    res = acontrario(src, dst, cls, max_iterations=1000, confidence=0.999, rng=0)  # bbox area
    assert res.model
    # the data chose its own threshold, several sigma wide
    assert res.threshold > 5.0
    assert np.count_nonzero(res.inliers & truth) > 0.85 * truth.sum()
    err = corner_error(res.model.matrix, TRUTH[name])
    # sigma 3 px: even the oracle (LS on the true inliers) is 0.4 / 1.7 px off here
    assert err < oracle_error(name, src, dst, truth) + (0.6 if name == "similarity" else 1.2)
    assert err < (1.0 if name == "similarity" else 3.0)
    # a fixed 1 px RANSAC threshold keeps only a small part of the true inliers
    m, inl = ransac(src, dst, cls, threshold=1.0, max_iterations=1000, confidence=0.999, rng=0)
    assert np.count_nonzero(inl & truth) < 0.5 * truth.sum()


def test_pure_noise_is_not_meaningful():
    g = np.random.default_rng(13)
    src = g.uniform(0, 640, (200, 2))
    dst = g.uniform(0, 640, (200, 2))
    res = acontrario(src, dst, MODELS.get("homography"), max_iterations=300, rng=0)
    assert not res.model
    assert "meaningful" in res.model.reason or "too few" in res.model.reason


def test_nfa_curve_shape_and_sign():
    r = np.concatenate([np.full(50, 0.5), np.full(50, 300.0)])
    c = log_nfa_curve(r, 2, 640 * 480)
    assert c.shape == (98,)
    assert c.min() < 0 and np.argmin(c) == 47  # k = 50 (index k - s - 1)


def test_degenerate_input():
    res = acontrario(np.zeros((2, 2)), np.zeros((2, 2)), MODELS.get("similarity"), rng=0)
    assert not res.model
    same = np.tile([[3.0, 3.0]], (30, 1))
    res = acontrario(same, same, MODELS.get("affine"), rng=0, max_iterations=20)
    assert not res.model
