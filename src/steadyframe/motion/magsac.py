"""MAGSAC++ scoring and sigma-consensus++ refinement over any motion model.

After "MAGSAC++, a fast, reliable and accurate robust estimator" (Barath,
Noskova, Ivashechkin, Matas).  Instead of counting the pairs under one
threshold, MAGSAC++ marginalises over the noise scale sigma, uniformly in
``(0, sigma_max]``: for a given sigma a pair's residual ``r`` follows a chi
distribution with ``nu`` degrees of freedom -- ``nu = 4``, the dimension of a
point correspondence ``(x1, y1, x2, y2)``, as in the MAGSAC++ paper's
experiments -- and integrating over sigma gives

* the IRLS weight ``w(r) = G(a, r**2 / (2 sigma_max**2)) - G(a, k**2 / 2)``
  for ``r <= k sigma_max`` (0 beyond), with ``a = (nu - 1) / 2``, ``G`` the
  upper incomplete gamma function and ``k`` below;
* the loss ``rho(r) = integral_0^r t w(t) dt``, in closed form
  ``sigma_max**2 (X G(a, X) + g(a + 1, X) - X G(a, k**2 / 2))`` with
  ``X = r**2 / (2 sigma_max**2)`` and ``g`` the lower incomplete gamma, constant
  beyond ``k sigma_max``.

Hypotheses from random minimal samples are scored by their summed loss (lower
is better); the best one is refined by sigma-consensus++ -- weighted least
squares with the weights ``w(r)`` of its residuals, repeated while the loss
falls.  Each new best hypothesis is polished by a few such rounds at once
(local optimisation).  ``k`` is the 0.99 quantile of the chi distribution
(3.64 for ``nu = 4``): a pair past ``k sigma_max`` has no weight.  As in
OpenCV's MAGSAC++, the caller's ``threshold`` is the largest noise scale
considered (``sigma_max``, unless given apart) and says which pairs are
reported as inliers (residual <= ``threshold``); their share drives the
adaptive iteration count as in RANSAC.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gamma as _gamma_fn
from scipy.special import gammainc, gammaincc, gammaincinv

from .models import FailedEstimation
from .ransac import Hypotheses, pairs_count, valid_pairs

__all__ = ["magsac", "magsac_weight", "magsac_loss", "K_SIGMA"]

_NU = 4
_A = (_NU - 1) / 2.0
#: Cut-off in units of sigma_max: the 0.99 quantile of the chi distribution, ``nu`` dof.
K_SIGMA = math.sqrt(2.0 * float(gammaincinv(_NU / 2.0, 0.99)))
_G_A = _gamma_fn(_A)
_G_A1 = _gamma_fn(_A + 1.0)
_LO_ROUNDS = 3
_FINAL_ROUNDS = 10


def _upper(a_gamma, a, x):
    return gammaincc(a, x) * a_gamma


def magsac_weight(r, sigma_max: float) -> np.ndarray:
    """MAGSAC++ IRLS weight of residuals ``r`` (px); 0 past ``K_SIGMA * sigma_max``."""
    r = np.asarray(r, np.float64)
    s2 = float(sigma_max) ** 2
    x = np.minimum(r * r / (2.0 * s2), K_SIGMA ** 2 / 2.0)
    w = _upper(_G_A, _A, x) - _upper(_G_A, _A, K_SIGMA ** 2 / 2.0)
    return np.where(np.isfinite(r) & (r <= K_SIGMA * sigma_max), np.maximum(w, 0.0), 0.0)


def magsac_loss(r, sigma_max: float) -> np.ndarray:
    """MAGSAC++ loss of residuals ``r`` (px); constant past ``K_SIGMA * sigma_max`` and for non-finite ``r``."""
    r = np.asarray(r, np.float64)
    s2 = float(sigma_max) ** 2
    cap = K_SIGMA ** 2 / 2.0
    x = np.where(np.isfinite(r), np.minimum(r * r / (2.0 * s2), cap), cap)
    return s2 * (x * _upper(_G_A, _A, x) + gammainc(_A + 1.0, x) * _G_A1 - x * _upper(_G_A, _A, cap))


def _sigma_consensus(model_cls, model, loss, vs, vd, sigma_max, rounds):
    """sigma-consensus++: weighted least squares with the MAGSAC++ weights of the
    residuals, repeated while the summed loss falls; returns (model, loss)."""
    for _ in range(rounds):
        w = magsac_weight(model.residuals(vs, vd), sigma_max)
        if np.count_nonzero(w > 0) < model_cls.min_samples:
            break
        cand = model_cls.from_estimate(vs, vd, weights=w)
        if not cand:
            break
        c_loss = float(magsac_loss(cand.residuals(vs, vd), sigma_max).sum())
        if not c_loss < loss:
            break
        model, loss = cand, c_loss
    return model, loss


def magsac(src, dst, model_cls, *, threshold: float, max_iterations: int = 1000,
           confidence: float = 0.99, rng=None, min_inliers: int | None = None,
           sigma_max: float | None = None):
    """Robustly fit ``model_cls`` to point pairs by MAGSAC++ (see the module docstring).

    Same interface as :func:`~steadyframe.motion.ransac.ransac`: returns
    ``(model, inliers)``, ``model`` falsy
    (:class:`~steadyframe.motion.models.FailedEstimation`) on failure,
    ``inliers`` an ``(N,)`` mask of the pairs within ``threshold``.
    ``sigma_max`` (default ``threshold``) is the largest noise scale
    marginalised over.
    """
    sm = float(threshold if sigma_max is None else sigma_max)
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pairs = valid_pairs(src, dst, model_cls, min_inliers)
    if isinstance(pairs, FailedEstimation):
        return pairs, np.zeros(pairs_count(src, dst), bool)
    n, s, need, vidx, vs, vd = pairs
    nv = vidx.size
    empty = np.zeros(n, bool)

    best, best_loss = None, math.inf
    hypotheses = Hypotheses(rng, vs, vd, model_cls, max_iterations, confidence)
    for hyp in hypotheses:
        loss = float(magsac_loss(hyp.residuals(vs, vd), sm).sum())
        if loss < best_loss:
            # a new best is polished at once (local optimisation), so the
            # iteration count adapts to its refined support
            best, best_loss = _sigma_consensus(model_cls, hyp, loss, vs, vd, sm, _LO_ROUNDS)
            r = best.residuals(vs, vd)
            hypotheses.support(np.count_nonzero(r <= threshold) / nv)
    if best is None:
        return FailedEstimation("no non-degenerate sample found"), empty
    best, best_loss = _sigma_consensus(model_cls, best, best_loss, vs, vd, sm, _FINAL_ROUNDS)
    inl = best.residuals(vs, vd) <= threshold
    inliers = empty.copy()
    inliers[vidx] = inl
    cnt = int(np.count_nonzero(inl))
    if cnt < need:
        return FailedEstimation(f"too few inliers: {cnt} < {need}"), inliers
    return best, inliers
