import numpy as np

from steadyframe.motion import Rigid
from steadyframe.motion.rigid2pt import DEFAULT_ITERATIONS, DEFAULT_THRESHOLD, MIN_REFIT, rigid2pt

from ._synth import TRUTH, corner_error, make_pairs


def test_seed_defaults():
    assert (DEFAULT_ITERATIONS, DEFAULT_THRESHOLD, MIN_REFIT) == (20, 2.5, 50)


def test_recovers_rigid_motion_and_refits():
    src, dst, truth = make_pairs(TRUTH["rigid"], n=500, sigma=1.0, outliers=0.4, seed=5)
    res = rigid2pt(src, dst, rng=np.random.default_rng(0))
    assert isinstance(res.model, Rigid)
    assert res.refined  # ~290 inliers >= 50
    assert res.iterations == 20
    assert corner_error(res.model.matrix, TRUTH["rigid"]) < 0.3
    assert np.count_nonzero(res.inliers & truth) > 0.85 * truth.sum()


def _few_inliers(n_in, seed):
    """n_in exact inliers plus 20 outliers."""
    g = np.random.default_rng(seed)
    src = g.uniform(0, 600, (n_in + 20, 2))
    M = TRUTH["rigid"]
    dst = src @ M[:2, :2].T + M[:2, 2]
    dst[n_in:] = g.uniform(0, 600, (20, 2))
    return src, dst


def test_no_refit_below_fifty_inliers():
    src, dst = _few_inliers(40, 6)
    res = rigid2pt(src, dst, rng=0, iterations=50)
    assert res.model and np.count_nonzero(res.inliers) >= 40
    assert np.count_nonzero(res.inliers) < MIN_REFIT
    assert not res.refined
    # the hypothesis is one of the two-point solutions, still exact on noiseless data
    assert corner_error(res.model.matrix, TRUTH["rigid"]) < 1e-6


def test_refit_at_fifty_or_more():
    src, dst = _few_inliers(60, 7)
    res = rigid2pt(src, dst, rng=0, iterations=50)
    assert res.refined and np.count_nonzero(res.inliers) >= 60


def test_pairwise_distance_constraint_rejects_samples():
    src, dst, _ = make_pairs(TRUTH["rigid"], n=300, outliers=0.6, seed=8)
    res = rigid2pt(src, dst, rng=0)
    assert res.rejected_samples > 0 and res.iterations == 20


def test_failures():
    res = rigid2pt(np.zeros((1, 2)), np.zeros((1, 2)), rng=0)
    assert not res.model and not res.refined
    same = np.tile([[1.0, 1.0]], (30, 1))
    res = rigid2pt(same, same, rng=0)
    assert not res.model
