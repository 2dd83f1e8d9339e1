"""Synthetic correspondences with a known motion (shared by the motion tests)."""

from __future__ import annotations

import numpy as np

from steadyframe.motion import compose_similarity

SIZE = (640, 480)  # width, height

TRUTH = {
    "translation": compose_similarity(6.5, -3.25, 0.0, 1.0),
    "rigid": compose_similarity(6.5, -3.25, np.deg2rad(2.0), 1.0),
    "similarity": compose_similarity(6.5, -3.25, np.deg2rad(2.0), 1.03),
    "affine": np.array([[1.02, 0.015, 5.0], [-0.01, 0.985, -4.0], [0.0, 0.0, 1.0]]),
    "homography": np.array([[1.02, 0.015, 5.0], [-0.01, 0.985, -4.0], [2e-5, -1.5e-5, 1.0]]),
}


def apply(M, pts):
    p = np.asarray(pts, np.float64)
    q = p @ M[:2, :2].T + M[:2, 2]
    z = p @ M[2, :2] + M[2, 2]
    return q / z[:, None]


def make_pairs(M, n=500, sigma=1.0, outliers=0.4, seed=0, size=SIZE):
    """(src, dst, is_inlier): float32 points in a ``size`` frame."""
    g = np.random.default_rng(seed)
    w, h = size
    src = g.uniform([0, 0], [w - 1, h - 1], (n, 2))
    dst = apply(M, src) + g.normal(0.0, sigma, (n, 2))
    n_out = int(round(outliers * n))
    is_in = np.ones(n, bool)
    out_idx = g.choice(n, n_out, replace=False)
    dst[out_idx] = g.uniform([0, 0], [w - 1, h - 1], (n_out, 2))
    is_in[out_idx] = False
    return src.astype(np.float32), dst.astype(np.float32), is_in


def corner_error(A, B, size=SIZE):
    """Largest distance between the frame corners mapped by A and by B."""
    w, h = size
    c = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64)
    d = apply(np.asarray(A, np.float64), c) - apply(np.asarray(B, np.float64), c)
    return float(np.hypot(d[:, 0], d[:, 1]).max())


# Corner-error tolerances (px) for 500 pairs, sigma 1 px, 40 % outliers, 640x480.
# Even least squares on the *true* inliers (the oracle) has a median corner error
# of ~0.19 (similarity), ~0.30 (affine), ~0.44 px (homography) at this noise, so
# 0.3 px is only a fair absolute bound up to 4 dof; estimators are also held to
# within ORACLE_MARGIN of the oracle.
TOL = {"translation": 0.3, "rigid": 0.3, "similarity": 0.3, "affine": 0.6, "homography": 0.9}
ORACLE_MARGIN = 0.2


def oracle_error(name, src, dst, is_in):
    from steadyframe.motion import MODELS

    m = MODELS.get(name).from_estimate(src[is_in], dst[is_in])
    return corner_error(m.matrix, TRUTH[name])
