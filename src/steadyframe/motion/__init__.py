"""Motion models and robust fitting.

Models (:mod:`.models`) are small objects holding a 3x3 float64 matrix that
maps previous-frame points onto current-frame points.  :func:`fit_motion` is
the entry point the pipeline calls: moving-object rejection by spatially spread consensus
(optional; :class:`MotionPrior` carries what it learns across frames), a
named robust estimator from :data:`ESTIMATORS`, inlier and plausibility
checks, and a :class:`~steadyframe.types.MotionFit`.  :func:`align_direct` is
the feature-free fallback (phase correlation + ECC).
"""

from __future__ import annotations

import math

import numpy as np

from .consensus import MotionPrior, background_consensus, motion_prior
from .direct import align_direct
from .estimators import ESTIMATORS, fit_motion, reject_moving
from .models import (
    MODELS,
    Affine,
    FailedEstimation,
    Homography,
    MotionModel,
    Rigid,
    Similarity,
    Translation,
)
from .ransac import ransac

__all__ = [
    "MODELS",
    "ESTIMATORS",
    "fit_motion",
    "reject_moving",
    "background_consensus",
    "MotionPrior",
    "motion_prior",
    "align_direct",
    "ransac",
    "MotionModel",
    "FailedEstimation",
    "Translation",
    "Rigid",
    "Similarity",
    "Affine",
    "Homography",
    "decompose",
    "compose_similarity",
]


def decompose(matrix) -> dict:
    """``dict(tx, ty, angle_deg, scale)`` of a motion matrix, about the origin.

    The angle and scale are those of the closest similarity of the 2x2 part
    (exact for translation / rigid / similarity); a homography is first
    normalized by ``matrix[2, 2]``.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 3) and m[2, 2] != 0 and m[2, 2] != 1:
        m = m / m[2, 2]
    a = 0.5 * (m[0, 0] + m[1, 1])
    b = 0.5 * (m[1, 0] - m[0, 1])
    return {
        "tx": float(m[0, 2]),
        "ty": float(m[1, 2]),
        "angle_deg": math.degrees(math.atan2(b, a)),
        "scale": float(math.hypot(a, b)),
    }


def compose_similarity(tx: float, ty: float, angle_rad: float, scale: float = 1.0) -> np.ndarray:
    """3x3 similarity: rotate by ``angle_rad`` and scale about the origin, then shift."""
    c, s = scale * math.cos(angle_rad), scale * math.sin(angle_rad)
    return np.array([[c, -s, tx], [s, c, ty], [0.0, 0.0, 1.0]], dtype=np.float64)
