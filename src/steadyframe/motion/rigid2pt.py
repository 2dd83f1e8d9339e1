"""the comparative study's 2-point rigid RANSAC (tx, ty, theta).

As the seed describes it:

1. ``k`` random minimal samples of two point pairs (the seed uses k = 15, 17,
   20; default 20), a fixed count -- no adaptive stopping;
2. the rigid hypothesis of each sample, computed in closed form;
3. its consensus set: pairs with ``||T(p) - q|| <= threshold`` (2.5 px);
4. the hypothesis with the most inliers wins;
5. only when it has at least ``min_refit`` (50) inliers is the motion refined:
   closed-form least-squares rigid fit (2-D Procrustes, rotation without
   scale) on all its inliers, whose consensus set is then re-evaluated.
   With fewer inliers the two-point hypothesis is returned as is.

The seed's "maximum pairwise distance constraint" lost its formula in the text
we have; it is implemented as the geometric consistency a rigid motion
implies for a sample: the two pairs are used only if
``| ||q1 - q2|| - ||p1 - p2|| | <= 2 * threshold`` (a rigid map preserves
distances; each end may be off by ``threshold``) and ``||p1 - p2|| >=
min_separation`` (too-close points give an ill-conditioned angle).  Samples
failing it are discarded and replaced (up to ``10 k`` draws in all) so that
``k`` hypotheses are evaluated.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .models import FailedEstimation, Rigid, _points
from .ransac import _sample_indices

__all__ = ["rigid2pt", "Rigid2ptResult", "DEFAULT_ITERATIONS", "DEFAULT_THRESHOLD", "MIN_REFIT"]

DEFAULT_ITERATIONS = 20
DEFAULT_THRESHOLD = 2.5
MIN_REFIT = 50


class Rigid2ptResult(NamedTuple):
    """What :func:`rigid2pt` found.

    model : Rigid or FailedEstimation
    inliers : (N,) bool
    refined : bool
        Whether the least-squares refit on all inliers happened (>= min_refit).
    iterations : int
        Hypotheses evaluated.
    rejected_samples : int
        Samples discarded by the pairwise-distance constraint.
    """

    model: object
    inliers: np.ndarray
    refined: bool
    iterations: int
    rejected_samples: int


def rigid2pt(src, dst, *, threshold: float = DEFAULT_THRESHOLD,
             iterations: int = DEFAULT_ITERATIONS, min_refit: int = MIN_REFIT,
             min_separation: float = 4.0, rng=None) -> Rigid2ptResult:
    """the comparative study's rigid RANSAC; see the module docstring."""
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    src = _points(src)
    dst = _points(dst)
    n = src.shape[0]
    empty = np.zeros(n, bool)
    if src.shape != dst.shape:
        return Rigid2ptResult(FailedEstimation(f"src {src.shape} and dst {dst.shape} differ"),
                              np.zeros(0, bool), False, 0, 0)
    valid = np.isfinite(src).all(axis=1) & np.isfinite(dst).all(axis=1)
    vidx = np.flatnonzero(valid)
    nv = vidx.size
    if nv < 2:
        return Rigid2ptResult(FailedEstimation(f"too few correspondences: {nv} < 2"), empty, False, 0, 0)
    vs, vd = src[vidx], dst[vidx]

    best, best_inl, best_cnt = None, None, -1
    k = max(int(iterations), 0)
    # draw up to 10 samples per iteration at once; keep the first k consistent ones
    pairs = _sample_indices(rng, nv, 2, max(10 * k, 1))
    dp = np.hypot(*(vs[pairs[:, 0]] - vs[pairs[:, 1]]).T)
    dq = np.hypot(*(vd[pairs[:, 0]] - vd[pairs[:, 1]]).T)
    good = (dp >= min_separation) & (np.abs(dq - dp) <= 2.0 * threshold)
    chosen = np.flatnonzero(good)[:k]
    rejected = int(np.count_nonzero(~good[: chosen[-1] + 1])) if chosen.size else int(pairs.shape[0])
    done = 0
    for i, j in pairs[chosen]:
        hyp = Rigid.from_estimate(vs[[i, j]], vd[[i, j]])
        if not hyp:
            continue
        done += 1
        inl = hyp.residuals(vs, vd) <= threshold
        cnt = int(np.count_nonzero(inl))
        if cnt > best_cnt:
            best, best_inl, best_cnt = hyp, inl, cnt

    if best is None:
        return Rigid2ptResult(FailedEstimation("no consistent two-point sample found"),
                              empty, False, done, rejected)
    refined = False
    if best_cnt >= min_refit:
        ref = Rigid.from_estimate(vs[best_inl], vd[best_inl])
        if ref:
            best = ref
            best_inl = ref.residuals(vs, vd) <= threshold
            refined = True
    inliers = empty.copy()
    inliers[vidx] = best_inl
    return Rigid2ptResult(best, inliers, refined, done, rejected)
