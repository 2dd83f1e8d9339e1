"""Direct (intensity-based) alignment for feature-poor frames.

:func:`align_direct` initialises the translation by phase correlation
(``cv2.phaseCorrelate`` with a Hanning window), then refines the chosen model
with ECC (``cv2.findTransformECC``): translation -> ``MOTION_TRANSLATION``,
rigid -> ``MOTION_EUCLIDEAN``, affine -> ``MOTION_AFFINE``, homography ->
``MOTION_HOMOGRAPHY``, similarity -> ``MOTION_AFFINE`` then projected onto the
closest similarity (least squares over a grid of image points).

Convention.  ECC finds ``W`` maximizing the correlation of
``template(x)`` with ``input(W x)``.  We pass ``template = prev_gray`` and
``input = gray``: then ``prev(x) ~ gray(W x)``, i.e. a scene point at ``x`` in
the previous frame is at ``W x`` in the current one -- exactly our motion
convention (``matrix`` maps previous-frame points to current-frame points), so
``W`` is returned as is (no inversion).  ``cv2.phaseCorrelate(prev, gray)``
returns the shift ``d`` with ``gray(x + d) ~ prev(x)``, which is the same
direction.  ``tests/motion/test_direct.py`` checks both.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..types import MotionFit
from .models import MODELS, Similarity

__all__ = ["align_direct", "ECC_MOTION"]

ECC_MOTION = {
    "translation": cv2.MOTION_TRANSLATION,
    "rigid": cv2.MOTION_EUCLIDEAN,
    "similarity": cv2.MOTION_AFFINE,
    "affine": cv2.MOTION_AFFINE,
    "homography": cv2.MOTION_HOMOGRAPHY,
}

#: Images whose intensity standard deviation is below this are "uniform".
MIN_STD = 1e-3
#: ECC correlation below this is a failed alignment.
MIN_CORRELATION = 0.3


def _gray32(img) -> np.ndarray | None:
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a[..., :3].astype(np.float32), cv2.COLOR_RGB2GRAY)
    if a.ndim != 2:
        return None
    a = a.astype(np.float32)
    if a.dtype.kind != "f":  # pragma: no cover
        return None
    return a


def align_direct(prev_gray, gray, model: str, *, max_iterations: int = 50,
                 eps: float = 1e-6, gauss_filter: int = 5) -> MotionFit:
    """Align ``gray`` to ``prev_gray`` directly; see the module docstring.

    Parameters
    ----------
    prev_gray, gray : 2-D arrays (uint8 or float), same shape
        Previous and current analysis frames (3-channel input is converted).
    model : str
        A name in :data:`~steadyframe.motion.models.MODELS`
        (unknown names raise OptionError).
    max_iterations : int
        ECC iteration cap (``eps`` is its correlation-increment tolerance).

    Returns
    -------
    MotionFit
        ``matrix`` maps previous-frame points to current-frame points;
        ``inliers`` is an empty array; ``rmse`` is NaN (no correspondences).
        Falsy with a reason when the images are uniform / invalid, ECC does
        not converge, or OpenCV raises.
    """
    cls = MODELS.get(model)  # OptionError on unknown names
    empty = np.zeros(0, bool)

    def fail(reason: str) -> MotionFit:
        return MotionFit(None, empty, reason)

    a = _gray32(prev_gray)
    b = _gray32(gray)
    if a is None or b is None:
        return fail("direct alignment needs 2-D gray images")
    if a.shape != b.shape:
        return fail(f"direct alignment: frame shapes differ {a.shape} vs {b.shape}")
    h, w = a.shape
    if h < 8 or w < 8:
        return fail(f"direct alignment: frame too small ({w}x{h})")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return fail("direct alignment: non-finite pixels")
    if float(a.std()) < MIN_STD or float(b.std()) < MIN_STD:
        return fail("direct alignment: uniform image")

    try:
        win = cv2.createHanningWindow((w, h), cv2.CV_32F)
        (dx, dy), response = cv2.phaseCorrelate(a, b, win)
    except cv2.error as exc:
        return fail(f"phase correlation failed: {_short(exc)}")
    if not (math.isfinite(dx) and math.isfinite(dy)):
        return fail("phase correlation failed: non-finite shift")

    motion = ECC_MOTION[model]
    if motion == cv2.MOTION_HOMOGRAPHY:
        warp = np.eye(3, dtype=np.float32)
    else:
        warp = np.eye(2, 3, dtype=np.float32)
    warp[0, 2], warp[1, 2] = dx, dy
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(max_iterations), float(eps))
    try:
        cc, warp = cv2.findTransformECC(a, b, warp, motion, criteria, None, int(gauss_filter))
    except cv2.error as exc:
        return fail(f"ECC did not converge: {_short(exc)}")
    W = np.eye(3)
    W[: warp.shape[0], :] = warp
    if not np.isfinite(W).all() or not math.isfinite(cc):
        return fail("ECC did not converge: non-finite warp")
    if cc < MIN_CORRELATION:
        return fail(f"ECC correlation too low: {cc:.2f} < {MIN_CORRELATION}")
    if model == "similarity":
        # closest similarity over the frame (not just the 2x2 part about the origin)
        gx, gy = np.meshgrid(np.linspace(0, w - 1, 5), np.linspace(0, h - 1, 5))
        g = np.column_stack([gx.ravel(), gy.ravel()])
        mapped = g @ W[:2, :2].T + W[:2, 2]
        sim = Similarity.from_estimate(g, mapped)
        if not sim:
            return fail(f"direct alignment: {sim.reason}")
        W = sim.matrix.copy()
    else:
        W = cls(matrix=W).matrix.copy()
    return MotionFit(W, empty, "", float("nan"))


def _short(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    return (lines[-1] if lines else type(exc).__name__)[:160]
