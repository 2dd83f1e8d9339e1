import dataclasses

import numpy as np
import pytest

from steadyframe.config import FitConfig
from steadyframe.motion import ESTIMATORS, fit_motion, reject_moving
from steadyframe.motion.estimators import check_estimator, estimator_settings, magsac_support
from steadyframe.types import MotionFit, OptionError

from ._synth import SIZE, TOL, TRUTH, apply, corner_error, make_pairs, oracle_error, ORACLE_MARGIN

ALL_MODELS = ["translation", "rigid", "similarity", "affine", "homography"]
CASES = [(e, m) for e in ("ransac", "magsac", "acontrario") for m in ALL_MODELS] + [("rigid2pt", "rigid")]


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


@pytest.mark.parametrize("estimator", ["ransac", "magsac", "acontrario", "lstsq", "rigid2pt"])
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
    for est, model in [("ransac", "similarity"), ("magsac", "similarity"), ("magsac", "affine")]:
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


@pytest.mark.parametrize("model", ALL_MODELS)
def test_magsac_is_magsac_for_every_model(model):
    src, dst, _ = make_pairs(TRUTH[model], n=300, sigma=0.5, outliers=0.3, seed=34)
    r = ESTIMATORS.get("magsac")(src.astype(float), dst.astype(float), model,
                                 FitConfig(model=model, estimator="magsac"), np.random.default_rng(0), SIZE)
    opencv = model in ("affine", "homography") and magsac_support().get(model)
    assert r.info["backend"] == ("opencv.USAC_MAGSAC" if opencv else "steadyframe.magsac")
    assert r.model and corner_error(r.model.matrix, TRUTH[model]) < TOL[model]


def test_magsac_weights_and_loss():
    from steadyframe.motion.magsac import K_SIGMA, magsac_loss, magsac_weight

    sm = 0.6
    cut = K_SIGMA * sm
    r = np.linspace(0.0, 3.0, 61)
    w, loss = magsac_weight(r, sm), magsac_loss(r, sm)
    assert np.all(np.diff(w) <= 0) and w[0] > 0 and np.all(w[r >= cut] < 1e-12) and w[r < cut - 0.1].min() > 0
    assert np.all(np.diff(loss) >= 0) and loss[0] == 0
    assert np.allclose(loss[r >= cut], loss[-1]) and magsac_loss(np.inf, sm) == pytest.approx(loss[-1])
    # the loss is the integral of r * w(r): its derivative gives the weight back
    h = 1e-6
    mid = r[(r > 0.05) & (r < cut - 0.05)]
    d = (magsac_loss(mid + h, sm) - magsac_loss(mid - h, sm)) / (2 * h)
    np.testing.assert_allclose(d, mid * magsac_weight(mid, sm), rtol=1e-4)
    assert K_SIGMA == pytest.approx(3.6437, abs=1e-4)  # 0.99 quantile of the chi distribution, 4 dof


def test_check_estimator():
    for est in ("ransac", "magsac", "acontrario", "lstsq"):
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
    for est in ["ransac", "magsac", "acontrario"]:
        cfg = FitConfig(model="homography", estimator=est, seed=3)
        a, b = fit_motion(src, dst, cfg), fit_motion(src, dst, cfg)
        np.testing.assert_array_equal(a.matrix, b.matrix)
    for est in ["magsac", "rigid2pt"]:  # our own randomised estimators
        cfg = FitConfig(model="rigid", estimator=est, seed=3)
        a, b = fit_motion(src, dst, cfg), fit_motion(src, dst, cfg)
        np.testing.assert_array_equal(a.matrix, b.matrix)


@pytest.mark.parametrize("model", ALL_MODELS)
def test_own_magsac_fits_every_model(model):
    from steadyframe.motion import MODELS
    from steadyframe.motion.magsac import magsac

    src, dst, truth = make_pairs(TRUTH[model], n=500, sigma=1.0, outliers=0.4, seed=35)
    m, inl = magsac(src, dst, MODELS.get(model), threshold=2.5, max_iterations=1000, confidence=0.995, rng=0)
    assert m and inl.shape == (500,)
    err = corner_error(m.matrix, TRUTH[model])
    assert err < TOL[model] and err < oracle_error(model, src, dst, truth) + ORACLE_MARGIN
    assert np.count_nonzero(inl & ~truth) < 0.05 * truth.sum()


@pytest.mark.parametrize("model", ["translation", "rigid", "similarity"])
def test_own_magsac_bad_data(model):
    from steadyframe.motion import MODELS
    from steadyframe.motion.magsac import magsac

    cls = MODELS.get(model)
    same = np.tile([[10.0, 10.0]], (30, 1))
    bad = [(np.zeros((0, 2)), np.zeros((0, 2))), (np.full((20, 2), np.nan), np.zeros((20, 2))),
           (np.zeros((5, 2)), np.zeros((6, 2)))]
    if model != "translation":
        bad.append((same, same + 1))  # coincident points fix no rotation
    for src, dst in bad:
        m, _ = magsac(src, dst, cls, threshold=2.0, rng=0)
        assert not m and m.reason
