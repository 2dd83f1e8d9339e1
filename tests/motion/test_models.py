import math

import numpy as np
import pytest

from steadyframe.motion import MODELS, Affine, FailedEstimation, Homography, Rigid, Similarity, Translation
from steadyframe.motion.models import MotionModel

from ._synth import TRUTH, apply

NAMES = ["translation", "rigid", "similarity", "affine", "homography"]


def _pts(n, seed=0):
    return np.random.default_rng(seed).uniform(0, 640, (n, 2))


def test_registry_names_and_attributes():
    assert MODELS.names() == sorted(NAMES)
    expect = {"translation": (1, 2), "rigid": (2, 3), "similarity": (2, 4),
              "affine": (3, 6), "homography": (4, 8)}
    for name, (s, dof) in expect.items():
        cls = MODELS.get(name)
        assert cls.name == name and cls.min_samples == s and cls.dof == dof
        assert issubclass(cls, MotionModel)


@pytest.mark.parametrize("name", NAMES)
def test_from_estimate_exact(name):
    M = TRUTH[name]
    src = _pts(40)
    dst = apply(M, src)
    m = MODELS.get(name).from_estimate(src, dst)
    assert m, getattr(m, "reason", "")
    assert isinstance(m, MODELS.get(name))
    assert m.matrix.shape == (3, 3) and m.matrix.dtype == np.float64
    np.testing.assert_allclose(m.matrix, M, rtol=0, atol=1e-9)
    assert m.residuals(src, dst).max() < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_from_estimate_minimal_sample_exact(name):
    cls = MODELS.get(name)
    src = np.array([[10.0, 20.0], [300.0, 40.0], [50.0, 400.0], [500.0, 350.0]])[: cls.min_samples]
    m = cls.from_estimate(src, apply(TRUTH[name], src))
    assert m
    np.testing.assert_allclose(m.matrix, TRUTH[name], atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_inverse_and_call(name):
    m = MODELS.get(name)(matrix=TRUTH[name])
    inv = m.inverse
    assert type(inv) is type(m)
    p = _pts(10)
    np.testing.assert_allclose(inv(m(p)), p, atol=1e-9)
    prod = m.matrix @ inv.matrix
    np.testing.assert_allclose(prod / prod[2, 2], np.eye(3), atol=1e-12)


def test_residuals_are_euclidean():
    m = Translation(3.0, 4.0)
    r = m.residuals([[0, 0], [1, 1]], [[0, 0], [4, 5]])
    np.testing.assert_allclose(r, [5.0, 0.0])


def test_rigid_has_no_scale():
    src = _pts(30)
    dst = apply(TRUTH["similarity"], src)  # scale 1.03
    m = Rigid.from_estimate(src, dst)
    R = m.matrix[:2, :2]
    np.testing.assert_allclose(R @ R.T, np.eye(2), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert m.rotation == pytest.approx(math.radians(2.0), abs=1e-9)
    # a matrix with scale is projected onto the nearest rotation
    r2 = Rigid(matrix=TRUTH["similarity"])
    np.testing.assert_allclose(np.linalg.det(r2.matrix[:2, :2]), 1.0)


def test_params():
    s = Similarity(matrix=TRUTH["similarity"])
    a, b, tx, ty = s.params
    assert math.hypot(a, b) == pytest.approx(1.03) and s.scale == pytest.approx(1.03)
    assert (tx, ty) == pytest.approx((6.5, -3.25))
    r = Rigid(1.0, 2.0, 0.1)
    assert r.params == pytest.approx((1.0, 2.0, 0.1))


@pytest.mark.parametrize("name", NAMES)
def test_weights_ignore_zero_weighted_outliers(name):
    src = _pts(30)
    dst = apply(TRUTH[name], src)
    dst[:5] += 50.0
    w = np.ones(30)
    w[:5] = 0.0
    m = MODELS.get(name).from_estimate(src, dst, weights=w)
    assert m
    np.testing.assert_allclose(m.matrix, TRUTH[name], atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_degenerate_input_fails_cleanly(name):
    cls = MODELS.get(name)
    bad = []
    bad.append((np.zeros((0, 2)), np.zeros((0, 2))))  # empty
    bad.append((_pts(cls.min_samples - 1), _pts(cls.min_samples - 1, 1)))  # too few
    nan = _pts(10)
    nan[3, 0] = np.nan
    bad.append((nan, _pts(10)))  # NaN
    bad.append((_pts(5), _pts(6)))  # shape mismatch
    bad.append((_pts(8), _pts(8)))  # fine for least squares ... except weights below
    for i, (s, d) in enumerate(bad[:-1]):
        r = cls.from_estimate(s, d)
        assert not r and isinstance(r, FailedEstimation) and r.reason, (i, r)
    s, d = bad[-1]
    assert not cls.from_estimate(s, d, weights=np.zeros(8))
    assert not cls.from_estimate(s, d, weights=-np.ones(8))
    if name != "translation":
        same = np.tile([[100.0, 100.0]], (10, 1))  # coincident
        r = cls.from_estimate(same, same + 3)
        assert not r and "coincident" in r.reason


@pytest.mark.parametrize("cls", [Affine, Homography])
def test_collinear_fails(cls):
    t = np.linspace(0, 100, 12)
    src = np.column_stack([t, 2 * t + 1])
    r = cls.from_estimate(src, src + 5)
    assert not r and "collinear" in r.reason


def test_homography_minimal_collinear_triple():
    src = np.array([[0.0, 0.0], [10.0, 10.0], [20.0, 20.0], [0.0, 30.0]])
    r = Homography.from_estimate(src, src + 1)
    assert not r


def test_failed_estimation_is_falsy():
    f = FailedEstimation("why")
    assert not f and f.reason == "why" and "why" in repr(f)
