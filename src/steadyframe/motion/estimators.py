"""Robust estimators by name, moving-object rejection and :func:`fit_motion`.

``ESTIMATORS`` (a :class:`~steadyframe._registry.Registry`) holds

``ransac``
    OpenCV RANSAC where OpenCV has the model -- ``cv2.estimateAffinePartial2D``
    (similarity), ``cv2.estimateAffine2D`` (affine), ``cv2.findHomography``
    (homography), each with its Levenberg-Marquardt refinement on the inliers;
    our generic :func:`~steadyframe.motion.ransac.ransac` for translation and
    rigid (OpenCV has no true rigid estimator: its "partial" affine has a scale).
``magsac``
    MAGSAC++ for every model: OpenCV USAC MAGSAC++ (``cv2.USAC_MAGSAC``) for
    homography (``cv2.findHomography``) and affine (``cv2.estimateAffine2D``)
    when the installed OpenCV supports it (probed once, :func:`magsac_support`);
    our own MAGSAC++ scoring and sigma-consensus++ refinement
    (:mod:`~steadyframe.motion.magsac`) for translation, rigid and similarity,
    which OpenCV's MAGSAC++ does not fit (``estimateAffinePartial2D`` takes no
    USAC method), and for the others where the probe fails.  ``info["backend"]``
    says which ran.  ``threshold`` is the largest noise scale marginalised over
    and the residual limit of the reported inliers.
``rigid2pt``
    The comparative study's two-point rigid RANSAC
    (:mod:`~steadyframe.motion.rigid2pt`); the ``rigid`` model only -- any
    other raises OptionError.  It uses ``FitConfig``'s ``threshold`` and
    ``iterations`` as given; where those are left unset (None) the study's
    2.5 px and k = 20 apply (:data:`ESTIMATOR_DEFAULTS`).
``acontrario``
    ORSA (:mod:`~steadyframe.motion.acontrario`); ignores ``threshold``.
``lstsq``
    Plain least squares on all pairs; every valid pair is an inlier.

Each estimator is a callable ``(src, dst, model, cfg, rng, frame_size) ->
Estimate`` working on finite float64 points.  The rigid model is a true
rotation + translation whatever the estimator (all rigid paths go through
:class:`~steadyframe.motion.models.Rigid`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import cv2
import numpy as np

from .._registry import Registry
from ..config import FitConfig
from ..types import MotionFit, OptionError
from .acontrario import acontrario as _acontrario
from .consensus import background_consensus
from .rigid2pt import DEFAULT_ITERATIONS as _R2_K, DEFAULT_THRESHOLD as _R2_THR, rigid2pt as _rigid2pt
from .models import MODELS, FailedEstimation, Homography, Similarity, Affine
from .ransac import _refit, ransac

__all__ = ["ESTIMATORS", "Estimate", "fit_motion", "reject_moving", "magsac_support",
           "check_estimator", "estimator_settings", "ESTIMATOR_DEFAULTS",
           "SCALE_RANGE"]

ESTIMATORS: Registry = Registry("estimator")

#: A fit whose scale leaves this range is implausible (when frame_size is given).
SCALE_RANGE = (0.5, 2.0)

#: Inlier threshold (px) and iteration budget each estimator uses where
#: ``FitConfig`` leaves them unset (None); ``"*"`` is every other estimator.
#: The rigid2pt values are the comparative study's.
ESTIMATOR_DEFAULTS = {
    "*": {"threshold": 2.0, "iterations": 500},
    "rigid2pt": {"threshold": _R2_THR, "iterations": _R2_K},
}


class Estimate(NamedTuple):
    """An estimator's answer: model (or FailedEstimation), inlier mask, notes."""

    model: object
    inliers: np.ndarray
    info: dict


# --- helpers -------------------------------------------------------------------

def _cv_pts(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 1, 2)


def _from_cv(model_cls, M, src, dst, threshold, info):
    if M is None or np.size(M) == 0 or not np.isfinite(M).all():
        return Estimate(FailedEstimation("OpenCV found no model"), np.zeros(len(src), bool), info)
    model = model_cls(matrix=np.asarray(M, np.float64))
    inl = model.residuals(src, dst) <= threshold
    if np.count_nonzero(inl) >= model_cls.min_samples:
        # OpenCV refines on the consensus set of its best minimal sample; a
        # float64 least-squares refit with re-evaluated inliers is more accurate
        model, inl = _refit(model_cls, model, src, dst, threshold, inl)
    return Estimate(model, inl, info)


def _generic(src, dst, model, cfg, rng, frame_size, info=None):
    cls = MODELS.get(model)
    m, inl = ransac(src, dst, cls, threshold=cfg.threshold, max_iterations=cfg.iterations,
                    confidence=cfg.confidence, rng=rng)
    return Estimate(m, inl, dict(info or {}, backend="steadyframe.ransac"))


_MAGSAC_CACHE: dict[str, bool] = {}


def magsac_support() -> dict[str, bool]:
    """Which OpenCV entry points accept ``cv2.USAC_MAGSAC`` here (probed once)."""
    if not _MAGSAC_CACHE:
        flag = getattr(cv2, "USAC_MAGSAC", None)
        g = np.random.default_rng(1)
        s = g.uniform(0, 100, (30, 2)).astype(np.float32)
        d = (s * 1.01 + 3).astype(np.float32)
        for name, fn in (("homography", lambda: cv2.findHomography(s, d, flag, 2.0)),
                         ("affine", lambda: cv2.estimateAffine2D(s, d, method=flag)),
                         ("similarity", lambda: cv2.estimateAffinePartial2D(s, d, method=flag))):
            ok = False
            if flag is not None:
                try:
                    M, _ = fn()
                    ok = M is not None and np.size(M) > 0
                except (cv2.error, TypeError, ValueError):
                    ok = False
            _MAGSAC_CACHE[name] = ok
    return dict(_MAGSAC_CACHE)


def check_estimator(model: str, estimator: str) -> None:
    """Raise :class:`~steadyframe.types.OptionError` unless ``estimator`` can fit ``model``.

    Unknown names raise (listing the choices), as does ``rigid2pt`` with a
    model other than ``rigid``; every other estimator fits every model.  Meant
    for configuration time: the same check runs again in :func:`fit_motion`.
    """
    ESTIMATORS.get(estimator)
    MODELS.get(model)
    if estimator == "rigid2pt" and model != "rigid":
        raise OptionError(f"estimator 'rigid2pt' fits the rigid model only, not {model!r}")


def estimator_settings(cfg: FitConfig) -> tuple[float, int]:
    """(inlier threshold px, iterations) ``cfg.estimator`` will use: ``cfg``'s own
    values, or the estimator's defaults (:data:`ESTIMATOR_DEFAULTS`) where they
    are None."""
    d = ESTIMATOR_DEFAULTS.get(cfg.estimator, ESTIMATOR_DEFAULTS["*"])
    thr = d["threshold"] if cfg.threshold is None else float(cfg.threshold)
    its = d["iterations"] if cfg.iterations is None else int(cfg.iterations)
    return thr, its


# --- estimators -------------------------------------------------------------------

@ESTIMATORS.register("ransac")
def _est_ransac(src, dst, model, cfg, rng, frame_size):
    """OpenCV RANSAC for similarity / affine / homography, generic RANSAC otherwise."""
    thr = cfg.threshold
    info = {"backend": "opencv.RANSAC"}
    if model == "similarity":
        M, _ = cv2.estimateAffinePartial2D(_cv_pts(src), _cv_pts(dst), method=cv2.RANSAC,
                                           ransacReprojThreshold=thr, maxIters=cfg.iterations,
                                           confidence=cfg.confidence, refineIters=10)
        return _from_cv(Similarity, M, src, dst, thr, info)
    if model == "affine":
        M, _ = cv2.estimateAffine2D(_cv_pts(src), _cv_pts(dst), method=cv2.RANSAC,
                                    ransacReprojThreshold=thr, maxIters=cfg.iterations,
                                    confidence=cfg.confidence, refineIters=10)
        return _from_cv(Affine, M, src, dst, thr, info)
    if model == "homography":
        H, _ = cv2.findHomography(_cv_pts(src), _cv_pts(dst), cv2.RANSAC, thr,
                                  maxIters=cfg.iterations, confidence=cfg.confidence)
        return _from_cv(Homography, H, src, dst, thr, info)
    return _generic(src, dst, model, cfg, rng, frame_size)


@ESTIMATORS.register("magsac")
def _est_magsac(src, dst, model, cfg, rng, frame_size):
    """MAGSAC++: OpenCV's for homography / affine where it has them, ours otherwise."""
    thr = cfg.threshold
    sup = magsac_support()
    info = {"backend": "opencv.USAC_MAGSAC"}
    if model == "homography" and sup.get("homography"):
        H, _ = cv2.findHomography(_cv_pts(src), _cv_pts(dst), cv2.USAC_MAGSAC, thr,
                                  maxIters=cfg.iterations, confidence=cfg.confidence)
        return _from_cv(Homography, H, src, dst, thr, info)
    if model == "affine" and sup.get("affine"):
        M, _ = cv2.estimateAffine2D(_cv_pts(src), _cv_pts(dst), method=cv2.USAC_MAGSAC,
                                    ransacReprojThreshold=thr, maxIters=cfg.iterations,
                                    confidence=cfg.confidence)
        return _from_cv(Affine, M, src, dst, thr, info)
    from .magsac import magsac as _magsac  # imported on use: scipy.special costs 0.2 s of start-up

    m, inl = _magsac(src, dst, MODELS.get(model), threshold=thr, max_iterations=cfg.iterations,
                     confidence=cfg.confidence, rng=rng)
    return Estimate(m, inl, {"backend": "steadyframe.magsac"})


@ESTIMATORS.register("rigid2pt")
def _est_rigid2pt(src, dst, model, cfg, rng, frame_size):
    """The comparative study's 2-point rigid RANSAC (rigid model only), with ``cfg``'s
    threshold and iterations."""
    if model != "rigid":
        raise OptionError(f"estimator 'rigid2pt' fits the rigid model only, not {model!r}")
    thr, k = cfg.threshold, cfg.iterations
    res = _rigid2pt(src, dst, threshold=thr, iterations=k, rng=rng)
    return Estimate(res.model, res.inliers,
                    {"backend": "rigid2pt", "refined": res.refined, "iterations": res.iterations,
                     "threshold": thr, "rejected_samples": res.rejected_samples})


@ESTIMATORS.register("acontrario")
def _est_acontrario(src, dst, model, cfg, rng, frame_size):
    """ORSA a-contrario RANSAC (no threshold)."""
    res = _acontrario(src, dst, MODELS.get(model), max_iterations=cfg.iterations,
                         confidence=cfg.confidence, rng=rng, frame_size=frame_size)
    return Estimate(res.model, res.inliers,
                    {"backend": "acontrario", "log_nfa": res.log_nfa, "threshold": res.threshold})


@ESTIMATORS.register("lstsq")
def _est_lstsq(src, dst, model, cfg, rng, frame_size):
    """Least squares on all pairs (no robustness)."""
    m = MODELS.get(model).from_estimate(src, dst)
    return Estimate(m, np.ones(len(src), bool), {"backend": "lstsq"})


# --- moving-object rejection -------------------------------------------------

def reject_moving(src, dst, threshold: float, *, prior=None, frame_size=None,
                  model: str = "similarity", rng=None) -> np.ndarray:
    """Mask of pairs that move with the background (moving-object rejection).

    The background is the motion whose support is spread over the most of
    the frame, the camera's recent motion ``prior`` (see :func:`fit_motion`)
    helping to tell it from an object of comparable spread
    (:func:`~steadyframe.motion.consensus.background_consensus`); pairs whose
    residual from it (``model`` refit on its support) exceeds ``threshold``
    pixels are dropped (False).  Non-finite pairs are always False.
    ``threshold <= 0`` keeps every finite pair.  ``threshold`` must stay
    above the matching noise and below about two thirds of the relative speed
    of the objects to reject (a compromise motion can fit both otherwise).
    """
    return background_consensus(src, dst, threshold, model=model, prior=prior,
                                frame_size=frame_size, rng=rng).mask


# --- entry point -------------------------------------------------------------------

def _plausibility(matrix: np.ndarray, cfg: FitConfig, frame_size) -> str:
    w, h = float(frame_size[0]), float(frame_size[1])
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = matrix @ c
    if not abs(p[2]) > 1e-12:
        return "implausible motion: centre sent to infinity"
    moved = math.hypot(p[0] / p[2] - c[0], p[1] / p[2] - c[1])
    diag = math.hypot(w, h)
    if moved > cfg.max_shift * diag:
        return (f"implausible motion: centre moved {moved:.1f} px > "
                f"{cfg.max_shift:g} x diagonal ({cfg.max_shift * diag:.1f} px)")
    # local scale at the centre (Jacobian of the map there)
    m = matrix / p[2]
    J = m[:2, :2] - np.outer(m[:2, :] @ c, m[2, :2])
    det = float(np.linalg.det(J))
    if not det > 0:
        return "implausible motion: mirrored or singular map"
    scale = math.sqrt(det)
    lo, hi = SCALE_RANGE
    if not lo <= scale <= hi:
        return f"implausible motion: scale {scale:.3g} outside [{lo:g}, {hi:g}]"
    return ""


def fit_motion(src, dst, cfg: FitConfig, *, rng=None, frame_size=None, prior=None) -> MotionFit:
    """Fit ``cfg.model`` to point pairs with ``cfg.estimator``.

    Parameters
    ----------
    src, dst : (N, 2) array-like
        Pairs (previous frame, current frame), x-y.  Rows with NaN/inf are
        ignored (never inliers).
    cfg : FitConfig
        ``threshold`` / ``iterations`` left None take the estimator's
        defaults (:func:`estimator_settings`).
    rng : numpy Generator or int, optional
        Randomness of our estimators (default ``default_rng(cfg.seed)``);
        OpenCV's estimators are deterministic on their own.
    frame_size : (width, height), optional
        Enables the plausibility checks (centre shift ``> cfg.max_shift`` x
        diagonal, scale outside ``[0.5, 2]``) and gives the a-contrario
        estimator its image area (and the moving-object rejection its grid).
    prior : MotionPrior, (3, 3) array-like, sequence of (3, 3), or None
        The camera's recent frame-to-frame motion, used only by moving-object
        rejection (``cfg.reject_moving > 0``) to tell the background from an
        object of comparable spread.  Best a
        :class:`~steadyframe.motion.consensus.MotionPrior` kept for the
        stream (it also remembers the object's motion relative to the
        background over the frames); a motion, or recent motions (their
        median), give a one-frame prior; None lets the spread alone decide.

    Returns
    -------
    MotionFit
        ``matrix`` 3x3 float64 mapping src onto dst, ``inliers`` over all N
        input pairs, ``rmse`` of the inliers, ``moving`` the pairs dropped by
        moving-object rejection.  Failures are falsy with a
        reason: ``"too few correspondences: 5 < 12"``, ``"too few inliers: 7 <
        12"``, ``"implausible motion: ..."``, or the estimator's own reason.

    Raises
    ------
    OptionError
        Unknown estimator or model, or a model the estimator cannot fit
        (:func:`check_estimator`).  Bad data never raises.
    """
    est = ESTIMATORS.get(cfg.estimator)
    model_cls = MODELS.get(cfg.model)
    check_estimator(cfg.model, cfg.estimator)
    if cfg.threshold is None or cfg.iterations is None:
        thr, its = estimator_settings(cfg)
        cfg = dataclasses.replace(cfg, threshold=thr, iterations=its)
    try:
        s = np.asarray(src, dtype=np.float64)
        d = np.asarray(dst, dtype=np.float64)
        s = s.reshape(-1, 2) if s.size else np.zeros((0, 2))
        d = d.reshape(-1, 2) if d.size else np.zeros((0, 2))
    except (ValueError, TypeError) as exc:
        return MotionFit.failed(f"bad correspondences: {exc}")
    if s.shape != d.shape:
        return MotionFit.failed(f"bad correspondences: src {s.shape} and dst {d.shape} differ",
                                max(len(s), len(d)))
    n = s.shape[0]
    need = max(cfg.min_inliers, model_cls.min_samples)
    ok = np.isfinite(s).all(axis=1) & np.isfinite(d).all(axis=1)
    n_ok = int(np.count_nonzero(ok))
    if n_ok < need:
        return MotionFit.failed(f"too few correspondences: {n_ok} < {need}", n)
    if rng is None:
        rng = np.random.default_rng(cfg.seed)
    elif not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    n_moving = 0
    if cfg.reject_moving > 0:
        ok &= reject_moving(s, d, cfg.reject_moving, prior=prior, frame_size=frame_size,
                            model=cfg.model, rng=rng)
        n_kept = int(np.count_nonzero(ok))
        n_moving = n_ok - n_kept
        if n_kept < need:
            return MotionFit.failed(
                f"too few correspondences: {n_kept} < {need} after moving-object rejection", n)
    idx = np.flatnonzero(ok)
    vs, vd = s[idx], d[idx]
    try:
        res = est(vs, vd, cfg.model, cfg, rng, frame_size)
    except OptionError:
        raise
    except (cv2.error, np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
        return MotionFit.failed(f"estimator error: {str(exc).strip().splitlines()[-1][:120]}", n)
    model = res.model
    inliers = np.zeros(n, bool)
    if len(res.inliers) == len(idx):
        inliers[idx] = res.inliers
    if not model:
        reason = getattr(model, "reason", "estimation failed")
        return MotionFit.failed(reason, n)
    if cfg.model == "rigid" and not isinstance(model, model_cls):  # belt and braces
        model = model_cls(matrix=model.matrix)
    matrix = np.array(model.matrix, dtype=np.float64)
    if not np.isfinite(matrix).all():
        return MotionFit.failed("estimation failed: non-finite matrix", n)
    n_in = int(np.count_nonzero(inliers))
    if n_in < cfg.min_inliers:
        return MotionFit.failed(f"too few inliers: {n_in} < {cfg.min_inliers}", n)
    if frame_size is not None:
        why = _plausibility(matrix, cfg, frame_size)
        if why:
            return MotionFit.failed(why, n)
    r = model.residuals(s[inliers], d[inliers])
    rmse = float(np.sqrt(np.mean(r * r))) if r.size else float("nan")
    return MotionFit(matrix, inliers, "", rmse, moving=n_moving)
