"""A-contrario RANSAC (ORSA, Moisan & Stival 2004), for any motion model.

No inlier threshold is given: for each hypothesis the residuals of all ``n``
pairs are sorted, and for every ``k = s+1 .. n`` the number of false alarms

    NFA(k) = (n - s) * C(n, k) * C(k, s) * alpha_k ** (k - s)

is computed, with ``s`` the minimal sample size and ``alpha_k = pi r_k^2 / A``
the probability that a point uniformly spread over the image (area ``A``)
falls within the k-th smallest residual ``r_k`` of its prediction.  The
hypothesis and ``k`` with the smallest NFA win; the inliers are the ``k``
pairs with the smallest residuals (``r_k`` is the threshold the data chose).
The model is *meaningful* -- accepted -- only if ``log10 NFA < 0`` (fewer than
one expected false detection).  Once a meaningful model is found the
iteration budget shrinks like RANSAC's (``log(1-p) / log(1-w^s)`` with
``w = k / n``); the winner is then refit by least squares on its inliers,
re-selecting ``k`` each time, while the refit stays meaningful and until
the inlier set is stable (at most five rounds).

The image area comes from ``frame_size`` (width, height) when given, else
from the bounding box of the points.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .models import FailedEstimation
from .ransac import Hypotheses, pairs_count, valid_pairs

__all__ = ["acontrario", "AContrarioResult", "log_nfa_curve"]

_LN10 = math.log(10.0)


class AContrarioResult(NamedTuple):
    """model (or FailedEstimation), inliers mask, best log10 NFA, and the
    residual threshold the NFA selected (pixels)."""

    model: object
    inliers: np.ndarray
    log_nfa: float
    threshold: float


def _log_factorials(n: int) -> np.ndarray:
    """``ln(k!)`` for k = 0..n (exact sums of logs; no scipy import on the hot path)."""
    out = np.zeros(n + 1)
    if n > 0:
        out[1:] = np.cumsum(np.log(np.arange(1, n + 1, dtype=np.float64)))
    return out


class _NFA:
    """Precomputed terms of log10 NFA for ``n`` pairs, sample size ``s``, area ``A``."""

    def __init__(self, n: int, s: int, area: float, min_residual: float):
        self.n, self.s = n, s
        k = np.arange(s + 1, n + 1, dtype=np.float64)
        lf = _log_factorials(n)
        ki = k.astype(np.intp)
        log_cnk = (lf[n] - lf[ki] - lf[n - ki]) / _LN10
        log_cks = (lf[ki] - lf[s] - lf[ki - s]) / _LN10
        self.k = k
        self.base = math.log10(max(n - s, 1)) + log_cnk + log_cks
        self.ks = k - s
        self.log_alpha0 = math.log10(math.pi / area)
        self.min_r2 = min_residual ** 2

    def curve(self, residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(log10 NFA for k = s+1..n, sorted residuals)."""
        r = np.sort(residuals)
        rk = r[self.s:]
        with np.errstate(divide="ignore", invalid="ignore"):
            log_alpha = self.log_alpha0 + np.log10(np.maximum(rk * rk, self.min_r2))
        log_alpha = np.minimum(log_alpha, 0.0)
        log_alpha[~np.isfinite(log_alpha)] = 0.0
        return self.base + self.ks * log_alpha, r

    def best(self, residuals: np.ndarray) -> tuple[float, int, float]:
        """(min log10 NFA, its k, r_k)."""
        lnfa, r = self.curve(residuals)
        i = int(np.argmin(lnfa))
        return float(lnfa[i]), int(self.k[i]), float(r[self.s + i])


def log_nfa_curve(residuals, sample_size: int, area: float) -> np.ndarray:
    """log10 NFA(k) for ``k = s+1 .. n`` given a hypothesis' residuals."""
    res = np.asarray(residuals, np.float64).reshape(-1)
    return _NFA(res.size, sample_size, area, 1e-9).curve(res)[0]


def _area(src: np.ndarray, dst: np.ndarray, frame_size) -> float:
    if frame_size is not None:
        w, h = float(frame_size[0]), float(frame_size[1])
    else:
        pts = np.vstack([src, dst])
        w, h = (pts.max(axis=0) - pts.min(axis=0) + 1.0).tolist()
    return max(w * h, 1.0)


def acontrario(src, dst, model_cls, *, max_iterations: int = 1000, confidence: float = 0.99,
               rng=None, frame_size=None, min_inliers: int | None = None,
               refit: bool = True) -> AContrarioResult:
    """ORSA fit of ``model_cls``; see the module docstring.

    Parameters
    ----------
    frame_size : (width, height), optional
        Image size for the background probability; default: the points'
        bounding box.
    min_inliers : int, optional
        Fewer inliers than this (default ``min_samples + 1``) is a failure.
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    nan = float("nan")
    pairs = valid_pairs(src, dst, model_cls, min_inliers, extra=1)
    if isinstance(pairs, FailedEstimation):
        return AContrarioResult(pairs, np.zeros(pairs_count(src, dst), bool), nan, nan)
    n, s, need, vidx, vs, vd = pairs
    nv = vidx.size
    empty = np.zeros(n, bool)
    area = _area(vs, vd, frame_size)
    nfa = _NFA(nv, s, area, min_residual=1e-9 * math.sqrt(area))

    best = None
    best_lnfa, best_k, best_r = math.inf, 0, nan
    hypotheses = Hypotheses(rng, vs, vd, model_cls, max_iterations, confidence)
    for hyp in hypotheses:
        lnfa, k, rk = nfa.best(hyp.residuals(vs, vd))
        if lnfa < best_lnfa:
            best, best_lnfa, best_k, best_r = hyp, lnfa, k, rk
            if lnfa < 0:
                hypotheses.support(k / nv)

    if best is None:
        return AContrarioResult(FailedEstimation("no non-degenerate sample found"), empty, nan, nan)

    def support(model, k):
        r = model.residuals(vs, vd)
        order = np.argsort(r, kind="stable")
        m = np.zeros(nv, bool)
        m[order[:k]] = True
        return m

    inl = support(best, best_k)
    if refit and best_lnfa < 0:
        for _ in range(5):
            cand = model_cls.from_estimate(vs[inl], vd[inl])
            if not cand:
                break
            lnfa, k, rk = nfa.best(cand.residuals(vs, vd))
            if not lnfa < 0:
                break
            # the least-squares model of the selected inliers replaces the
            # minimal-sample hypothesis as long as it stays meaningful
            new_inl = support(cand, k)
            same = np.array_equal(new_inl, inl)
            best, best_lnfa, best_k, best_r, inl = cand, lnfa, k, rk, new_inl
            if same:
                break

    inliers = empty.copy()
    inliers[vidx] = inl
    if not best_lnfa < 0:
        return AContrarioResult(
            FailedEstimation(f"no meaningful model: log10 NFA = {best_lnfa:.1f} >= 0"),
            inliers, best_lnfa, best_r)
    if best_k < need:
        return AContrarioResult(FailedEstimation(f"too few inliers: {best_k} < {need}"),
                                inliers, best_lnfa, best_r)
    return AContrarioResult(best, inliers, best_lnfa, best_r)
