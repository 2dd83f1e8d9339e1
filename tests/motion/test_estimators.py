import dataclasses

import numpy as np
import pytest

from steadyframe.config import FitConfig
from steadyframe.motion import ESTIMATORS, fit_motion, reject_moving
from steadyframe.motion.estimators import check_estimator, estimator_settings, magsac_models, magsac_support
from steadyframe.types import MotionFit, OptionError

from ._synth import SIZE, TOL, TRUTH, apply, corner_error, make_pairs, oracle_error, ORACLE_MARGIN

ALL_MODELS = ["translation", "rigid", "similarity", "affine", "homography"]
CASES = ([(e, m) for e in ("ransac", "acontrario") for m in ALL_MODELS] + [("rigid2pt", "rigid")]
         + [("magsac", m) for m in magsac_models()])


def test_registry_names():
    assert ESTIMATORS.names() == ["acontrario", "lstsq", "magsac", "ransac", "rigid2pt"]
    assert isinstance(magsac_support(), dict)


@pytest.mark.parametrize("estimator,model", CASES)
def test_estimator_recovers_known_motion(estimator, model):
    src, dst, truth = make_pairs(TRUTH[model], n=500, sigma=1.0, outliers=0.4, seed=21)
    cfg = FitConfig(model=model, estimator=estimator, threshold=2.5, iterations=1000)
    fit = fit_motion(src, dst, cfg, frame_size=SIZE)
    assert fit, fit.reason
    assert isinstance(fit, MotionFit)
    assert fit.matrix.shape == (3, 3) and fit.matrix.dtype == np.float64
    assert fit.inliers.shape == (500,) and fit.inliers.dtype == bool
    err = corner_error(fit.matrix, TRUTH[model])
    assert err < TOL[model]
    assert err < oracle_error(model, src, dst, truth) + ORACLE_MARGIN
    assert np.count_nonzero(fit.inliers & truth) > 0.85 * truth.sum()
    assert np.count_nonzero(fit.inliers & ~truth) < 0.05 * truth.sum()
    assert 0.5 < fit.rmse < 2.5


@pytest.mark.parametrize("model", ALL_MODELS)
def test_lstsq_without_outliers(model):
    src, dst, _ = make_pairs(TRUTH[model], n=500, sigma=1.0, outliers=0.0, seed=22)
    fit = fit_motion(src, dst, FitConfig(model=model, estimator="lstsq"))
    assert fit and fit.inliers.all()
    assert corner_error(fit.matrix, TRUTH[model]) < TOL[model]


@pytest.mark.parametrize("estimator", ["ransac", "acontrario", "lstsq", "rigid2pt"])
def test_rigid_is_a_true_rotation(estimator):
    # data with 3 % zoom: a rigid fit must still have no scale
    src, dst, _ = make_pairs(TRUTH["similarity"], n=300, sigma=0.3, outliers=0.0, seed=23)
    fit = fit_motion(src, dst, FitConfig(model="rigid", estimator=estimator, threshold=20.0))
    assert fit, fit.reason
    R = fit.matrix[:2, :2]
    np.testing.assert_allclose(R @ R.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(fit.matrix[2], [0, 0, 1])


def test_unknown_names_raise_option_error():
    src, dst, _ = make_pairs(TRUTH["rigid"], n=50, seed=24)
    with pytest.raises(OptionError):
        fit_motion(src, dst, FitConfig(estimator="nope"))
    with pytest.raises(OptionError):
        FitConfig(model="nope")
    cfg = FitConfig()
    object.__setattr__(cfg, "model", "nope")  # bypass FitConfig's own check
    with pytest.raises(OptionError):
        fit_motion(src, dst, cfg)
    for model in ["translation", "similarity", "affine", "homography"]:
        with pytest.raises(OptionError):
            fit_motion(src, dst, FitConfig(model=model, estimator="rigid2pt"))


def test_too_few_correspondences():
    src, dst, _ = make_pairs(TRUTH["similarity"], n=5, outliers=0.0, seed=25)
    fit = fit_motion(src, dst, FitConfig())
    assert not fit and fit.reason == "too few correspondences: 5 < 12"
    assert fit.matrix is None and fit.inliers.shape == (5,) and not fit.inliers.any()


def test_too_few_inliers():
    g = np.random.default_rng(26)
    src = g.uniform(0, 600, (37, 2))
    dst = apply(TRUTH["similarity"], src)
    dst[7:] = g.uniform(0, 600, (30, 2))  # only 7 consistent pairs
    for est, model in [("ransac", "similarity"), ("magsac", "affine")]:
        fit = fit_motion(src, dst, FitConfig(estimator=est, model=model))
        assert not fit and fit.reason == "too few inliers: 7 < 12", (est, fit.reason)


def test_implausible_motion():
    src, dst, _ = make_pairs(TRUTH["translation"], n=200, outliers=0.0, seed=27)
    shift = dst + np.float32([300.0, 0.0])  # > 0.25 x 800 px diagonal
    fit = fit_motion(src, shift, FitConfig(model="translation"), frame_size=SIZE)
    assert not fit and fit.reason.startswith("implausible motion: centre moved")
    assert fit_motion(src, shift, FitConfig(model="translation"))  # no frame size: no check
    c = np.array([319.5, 239.5])
    zoom = ((src - c) * 2.5 + c).astype(np.float32)
    fit = fit_motion(src, zoom, FitConfig(model="similarity"), frame_size=SIZE)
    assert not fit and fit.reason.startswith("implausible motion: scale")


@pytest.mark.parametrize("estimator", ["ransac", "magsac", "acontrario", "lstsq", "rigid2pt"])
@pytest.mark.parametrize("case", ["empty", "nan", "coincident", "collinear", "mismatch", "ragged"])
def test_bad_data_never_raises(estimator, case):
    model = "rigid" if estimator == "rigid2pt" else "homography"
    g = np.random.default_rng(28)
    if case == "empty":
        src = dst = np.zeros((0, 2), np.float32)
    elif case == "nan":
        src = np.full((40, 2), np.nan)
        dst = g.uniform(0, 100, (40, 2))
    elif case == "coincident":
        src = dst = np.tile([[10.0, 10.0]], (40, 1))
    elif case == "collinear":
        t = np.linspace(0, 100, 40)
        src = np.column_stack([t, t])
        dst = src + 1
    elif case == "mismatch":
        src, dst = np.zeros((20, 2)), np.zeros((21, 2))
    else:
        src, dst = np.zeros(7), np.zeros(7)
    fit = fit_motion(src, dst, FitConfig(model=model, estimator=estimator), frame_size=SIZE)
    if model == "rigid" and case == "collinear":
        assert fit  # a rigid motion is defined by collinear points
    else:
        assert not fit and fit.reason and fit.matrix is None


def test_nan_rows_are_never_inliers():
    src, dst, _ = make_pairs(TRUTH["similarity"], n=200, outliers=0.2, seed=29)
    src[:5] = np.nan
    fit = fit_motion(src, dst, FitConfig())
    assert fit and fit.inliers.shape == (200,) and not fit.inliers[:5].any()


def test_reject_moving_drops_moving_cluster():
    g = np.random.default_rng(30)
    src = g.uniform(0, 600, (300, 2)).astype(np.float32)
    M = TRUTH["translation"]
    dst = apply(M, src) + g.normal(0, 0.5, (300, 2))
    moving = np.zeros(300, bool)
    moving[:90] = True  # 30 %
    dst[moving] += 20.0
    mask = reject_moving(src, dst, 8.0)
    assert not mask[moving].any()
    assert mask[~moving].all()
    # and fit_motion uses it: plain least squares becomes exact again
    cfg = FitConfig(model="translation", estimator="lstsq", reject_moving=8.0)
    fit = fit_motion(src, dst, cfg)
    assert fit and not fit.inliers[moving].any() and fit.inliers[~moving].all()
    assert corner_error(fit.matrix, M) < 0.2
    no = fit_motion(src, dst, dataclasses.replace(cfg, reject_moving=0.0))
    assert corner_error(no.matrix, M) > 5.0


def test_reject_moving_edge_cases():
    assert reject_moving(np.zeros((0, 2)), np.zeros((0, 2)), 5.0).shape == (0,)
    s = np.array([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0]])
    m = reject_moving(s, s + 1, 5.0)
    np.testing.assert_array_equal(m, [True, False, True])


def test_rigid2pt_respects_user_settings():
    src, dst, _ = make_pairs(TRUTH["rigid"], n=300, seed=31)
    est = ESTIMATORS.get("rigid2pt")
    for thr, its in ((2.0, 500), (3.0, 40)):
        r = est(src.astype(float), dst.astype(float), "rigid",
                FitConfig(model="rigid", estimator="rigid2pt", threshold=thr, iterations=its),
                np.random.default_rng(0), None)
        assert r.info["threshold"] == thr and r.info["iterations"] == its and r.info["refined"]


def _unset(cfg, *names):
    for name in names:  # what a configuration that leaves them to the estimator passes
        object.__setattr__(cfg, name, None)
    return cfg


def test_estimator_defaults_apply_only_when_unset():
    assert estimator_settings(FitConfig(estimator="rigid2pt", model="rigid")) == (2.0, 500)
    assert estimator_settings(_unset(FitConfig(estimator="rigid2pt", model="rigid"),
                                     "threshold", "iterations")) == (2.5, 20)
    assert estimator_settings(_unset(FitConfig(), "threshold", "iterations")) == (2.0, 500)
    assert estimator_settings(_unset(FitConfig(threshold=1.5), "iterations")) == (1.5, 500)
    # pairs 2.25 px off the motion: outliers at the user's 2.0 px, inliers at the study's 2.5 px
    g = np.random.default_rng(33)
    src = g.uniform(0, 600, (260, 2))
    dst = apply(TRUTH["rigid"], src)
    ang = g.uniform(0, 2 * np.pi, 60)
    dst[200:] += 2.25 * np.column_stack([np.cos(ang), np.sin(ang)])
    user = fit_motion(src, dst, FitConfig(model="rigid", estimator="rigid2pt", threshold=2.0))
    assert user and user.n_inliers == 200
    default = fit_motion(src, dst, _unset(FitConfig(model="rigid", estimator="rigid2pt"), "threshold"))
    assert default and default.n_inliers == 260


def test_magsac_refuses_models_it_cannot_fit():
    assert set(magsac_models()) <= {"similarity", "affine", "homography"}
    src, dst, _ = make_pairs(TRUTH["similarity"], n=100, seed=34)
    for model in ALL_MODELS:
        if model in magsac_models():
            check_estimator(model, "magsac")
            assert fit_motion(src, dst, FitConfig(model=model, estimator="magsac"))
        else:  # no quiet fallback to another estimator
            with pytest.raises(OptionError, match="magsac"):
                check_estimator(model, "magsac")
            with pytest.raises(OptionError, match="magsac"):
                fit_motion(src, dst, FitConfig(model=model, estimator="magsac"))


def test_check_estimator():
    for est in ("ransac", "acontrario", "lstsq"):
        for model in ALL_MODELS:
            check_estimator(model, est)
    check_estimator("rigid", "rigid2pt")
    with pytest.raises(OptionError, match="rigid model only"):
        check_estimator("similarity", "rigid2pt")
    with pytest.raises(OptionError):
        check_estimator("similarity", "nope")
    with pytest.raises(OptionError):
        check_estimator("nope", "ransac")


def test_fit_motion_is_deterministic():
    src, dst, _ = make_pairs(TRUTH["homography"], seed=32)
    for est in ["ransac", "acontrario"] + (["magsac"] if "homography" in magsac_models() else []):
        cfg = FitConfig(model="homography", estimator=est, seed=3)
        a, b = fit_motion(src, dst, cfg), fit_motion(src, dst, cfg)
        np.testing.assert_array_equal(a.matrix, b.matrix)
