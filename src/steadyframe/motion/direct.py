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

#: Images whose intensity standard deviation, after a Gaussian blur of sigma 2
#: (sensor noise removed), is below this many grey levels are "uniform": a
#: blank wall or a lens cap gives ECC nothing but vignetting and noise to fit.
MIN_STD = 2.0
#: ECC correlation below this is a failed alignment (a cut, or no texture).
MIN_CORRELATION = 0.6
#: Direct alignment runs on a copy whose longer side is at most this (pixels);
#: the result is scaled back.  Keeps a fallback frame to a few milliseconds.
MAX_SIDE = 512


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


def _reduce(a: np.ndarray, max_side: int) -> tuple[np.ndarray, float]:
    """``a`` halved until its longer side is <= max_side, and the total factor."""
    f = 1.0
    while max(a.shape) > max_side and min(a.shape) >= 32:
        a = cv2.pyrDown(a)
        f *= 0.5
    return a, f


def _unscale(W: np.ndarray, f: float) -> np.ndarray:
    """Motion at full size from motion ``W`` found on images scaled by ``f``."""
    if f == 1.0:
        return W
    off = 0.5 * f - 0.5
    S = np.array([[f, 0.0, off], [0.0, f, off], [0.0, 0.0, 1.0]])
    M = np.linalg.inv(S) @ W @ S
    return M / M[2, 2]


def align_direct(prev_gray, gray, model: str, *, max_iterations: int = 50,
                 eps: float = 1e-6, gauss_filter: int = 5, max_side: int = MAX_SIDE) -> MotionFit:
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
    max_side : int
        The images are halved until their longer side is at most this; the
        motion is returned at the input's scale.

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
    if min(a.shape) < 8:
        return fail(f"direct alignment: frame too small ({a.shape[1]}x{a.shape[0]})")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return fail("direct alignment: non-finite pixels")
    a, f = _reduce(a, max_side)
    b, _ = _reduce(b, max_side)
    h, w = a.shape
    texture = min(float(cv2.GaussianBlur(x, (0, 0), 2.0).std()) for x in (a, b))
    if texture < MIN_STD:
        return fail(f"direct alignment: uniform image (contrast {texture:.1f} < {MIN_STD} grey levels)")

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
    return MotionFit(_unscale(W, f), empty, "", float("nan"))


def _short(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    return (lines[-1] if lines else type(exc).__name__)[:160]
