"""Generic RANSAC over any :mod:`~steadyframe.motion.models` class.

Hypotheses come from random minimal samples (``model_cls.min_samples`` pairs),
are scored by their inlier count (residual <= ``threshold``; ties broken by the
smaller sum of inlier residuals), and the iteration budget adapts to the best
inlier ratio ``w`` found so far: ``k = log(1 - p) / log(1 - w**s)``, capped at
``max_iterations``.  The winner is refit by least squares on its inliers (and
the inlier set re-evaluated, up to three rounds while it keeps growing).
"""

from __future__ import annotations

import math

import numpy as np

from .models import FailedEstimation, _points

__all__ = ["ransac", "adaptive_iterations"]


def adaptive_iterations(inlier_ratio: float, sample_size: int, confidence: float) -> float:
    """Iterations needed to draw one all-inlier sample with probability ``confidence``."""
    w = min(max(float(inlier_ratio), 0.0), 1.0)
    ws = w ** sample_size
    if ws >= 1.0:
        return 1.0
    if ws <= 0.0:
        return math.inf
    denom = math.log1p(-ws)
    if denom == 0.0:
        return math.inf
    return math.log(max(1.0 - confidence, 1e-300)) / denom


def _sample_indices(rng: np.random.Generator, n: int, s: int, count: int) -> np.ndarray:
    """``count`` rows of ``s`` distinct indices in ``[0, n)``."""
    if s == 1:
        return rng.integers(0, n, size=(count, 1))
    out = rng.integers(0, n, size=(count, s))
    srt = np.sort(out, axis=1)
    bad = (np.diff(srt, axis=1) == 0).any(axis=1)
    for i in np.flatnonzero(bad):
        out[i] = rng.choice(n, s, replace=False)
    return out


def pairs_count(src, dst) -> int:
    """Rows of ``src`` when it and ``dst`` agree in shape, else 0 (the size of a failure's mask)."""
    a, b = _points(src), _points(dst)
    return a.shape[0] if a.shape == b.shape else 0


def valid_pairs(src, dst, model_cls, min_inliers: int | None, *, extra: int = 0):
    """``(n, s, need, vidx, vs, vd)``: the finite correspondences a robust fit can sample, or a FailedEstimation.

    ``s`` is the model's minimal sample; ``need = max(min_inliers, s + extra)``
    finite pairs are needed (and as many inliers).
    """
    src = _points(src)
    dst = _points(dst)
    n = src.shape[0]
    s = int(model_cls.min_samples)
    need = s + extra if min_inliers is None else max(int(min_inliers), s + extra)
    if src.shape != dst.shape:
        return FailedEstimation(f"src {src.shape} and dst {dst.shape} differ")
    vidx = np.flatnonzero(np.isfinite(src).all(axis=1) & np.isfinite(dst).all(axis=1))
    if vidx.size < need:
        return FailedEstimation(f"too few correspondences: {vidx.size} < {need}")
    return n, s, need, vidx, src[vidx], dst[vidx]


class Hypotheses:
    """Models fitted to random minimal samples of ``(vs, vd)``, the degenerate ones skipped.

    Samples are drawn until ``max_iterations``, or fewer once :meth:`support`
    reports the inlier ratio of the best model so far (the usual adaptive
    count for ``confidence``).  Shared by every sampling estimator here.
    """

    def __init__(self, rng, vs, vd, model_cls, max_iterations: int, confidence: float):
        self._rng, self._vs, self._vd, self._cls = rng, vs, vd, model_cls
        self._s = int(model_cls.min_samples)
        self._max = int(max_iterations)
        self._confidence = confidence
        self._needed = float(max_iterations)

    def support(self, inlier_ratio: float) -> None:
        """The best model so far has this inlier ratio: draw only as many samples as it takes."""
        self._needed = adaptive_iterations(inlier_ratio, self._s, self._confidence)

    def __iter__(self):
        it = 0
        samples = _minimal_samples(self._rng, len(self._vs), self._s, min(self._max, 64))
        while it < min(self._max, self._needed):
            idx = next(samples)
            it += 1
            hyp = self._cls.from_estimate(self._vs[idx], self._vd[idx])
            if hyp:
                yield hyp


def _minimal_samples(rng: np.random.Generator, n: int, s: int, first: int, batch: int = 64):
    """Endless stream of minimal samples (rows of ``s`` distinct indices), drawn in batches."""
    size = first
    while True:
        yield from _sample_indices(rng, n, s, size)
        size = batch


def _refit(model_cls, model, src, dst, threshold, inliers, rounds=3):
    """Least-squares refit on inliers, re-evaluating them while support does not shrink."""
    best_model, best_inl = model, inliers
    for _ in range(rounds):
        cand = model_cls.from_estimate(src[best_inl], dst[best_inl])
        if not cand:
            break
        inl = cand.residuals(src, dst) <= threshold
        if np.count_nonzero(inl) < np.count_nonzero(best_inl):
            # a refit that loses support is still the least-squares model of
            # the consensus set; keep it, with the set it was fit on
            best_model = cand
            break
        same = np.array_equal(inl, best_inl)
        best_model, best_inl = cand, inl
        if same:
            break
    return best_model, best_inl


def ransac(src, dst, model_cls, *, threshold: float, max_iterations: int = 1000,
           confidence: float = 0.99, rng=None, min_inliers: int | None = None,
           refit: bool = True):
    """Robustly fit ``model_cls`` to point pairs.

    Parameters
    ----------
    src, dst : (N, 2) array-like
        Point pairs (x-y); rows with NaN/inf are never inliers.
    model_cls : model class from :mod:`steadyframe.motion.models`
    threshold : float
        Inlier residual limit, pixels.
    max_iterations : int
        Upper bound on hypotheses (the adaptive count usually stops earlier).
    confidence : float
        Probability of drawing at least one outlier-free sample.
    rng : numpy Generator, int seed or None
    min_inliers : int, optional
        Fewer inliers than this (default ``model_cls.min_samples``) is a failure.
    refit : bool
        Least-squares refit on the inliers of the best hypothesis.

    Returns
    -------
    (model, inliers)
        ``model`` is an instance of ``model_cls`` or a falsy
        :class:`~steadyframe.motion.models.FailedEstimation`; ``inliers`` an
        ``(N,)`` bool mask (the best hypothesis' support even on failure).
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    pairs = valid_pairs(src, dst, model_cls, min_inliers)
    if isinstance(pairs, FailedEstimation):
        return pairs, np.zeros(pairs_count(src, dst), bool)
    n, s, need, vidx, vs, vd = pairs
    nv = vidx.size
    empty = np.zeros(n, bool)

    best_model = None
    best_inl = None
    best_count = -1
    best_cost = math.inf
    hypotheses = Hypotheses(rng, vs, vd, model_cls, max_iterations, confidence)
    for hyp in hypotheses:
        r = hyp.residuals(vs, vd)
        inl = r <= threshold
        cnt = int(np.count_nonzero(inl))
        if cnt < best_count:
            continue
        cost = float(r[inl].sum())
        if cnt > best_count or cost < best_cost:
            best_model, best_inl, best_count, best_cost = hyp, inl, cnt, cost
            hypotheses.support(cnt / nv)

    if best_model is None:
        return FailedEstimation("no non-degenerate sample found"), empty
    if refit and best_count >= s:
        best_model, best_inl = _refit(model_cls, best_model, vs, vd, threshold, best_inl)
    inliers = empty.copy()
    inliers[vidx] = best_inl
    cnt = int(np.count_nonzero(best_inl))
    if cnt < need:
        return FailedEstimation(f"too few inliers: {cnt} < {need}"), inliers
    return best_model, inliers
