"""Direct (intensity-based) alignment for feature-poor frames.

:func:`align_direct` initialises the translation by the output-motion
registration (phase correlation with saturated lights and their glow left out
and the noise low-passed, :class:`~steadyframe.metrics.OutputMotion`; plain
``cv2.phaseCorrelate`` when that finds no clear peak), then refines the chosen
model with ECC (``cv2.findTransformECC``, lights masked): translation ->
``MOTION_TRANSLATION``, rigid -> ``MOTION_EUCLIDEAN``, affine ->
``MOTION_AFFINE``, homography -> ``MOTION_HOMOGRAPHY``, similarity ->
``MOTION_AFFINE`` then projected onto the closest similarity (least squares
over a grid of image points).  A registered shift with a clear peak
(:data:`TRUSTED_RESPONSE`) stands on its own where ECC fails (noise swamps its
correlation in the dark) or wanders off it (:data:`ECC_DRIFT`).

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

from .._lights import light_mask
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
#: A registered shift whose correlation peak reaches this is trusted on its own
#: (sensor noise on a blank wall peaks at about 0.03; a dark, noisy scene
#: jolted by 30 px at 0.06-0.1): it seeds ECC, and stands where ECC fails.
TRUSTED_RESPONSE = 0.05
#: An ECC result whose frame centre lands farther than this (pixels, at the
#: alignment's scale) from the registered shift it started from is not taken.
ECC_DRIFT = 3.0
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
    # the shift is registered at up to twice the ECC's resolution (a fine
    # texture, dark and noisy, aliases when halved once more)
    full8 = [np.clip(x + 0.5, 0, 255).astype(np.uint8) for x in (a, b)]
    a, f = _reduce(a, max_side)
    b, _ = _reduce(b, max_side)
    h, w = a.shape
    texture = min(float(cv2.GaussianBlur(x, (0, 0), 2.0).std()) for x in (a, b))
    if texture < MIN_STD:
        return fail(f"direct alignment: uniform image (contrast {texture:.1f} < {MIN_STD} grey levels)")

    reg8, g = full8, 1.0
    while max(reg8[0].shape) > 2 * max_side:
        reg8 = [cv2.resize(x, (x.shape[1] // 2, x.shape[0] // 2), interpolation=cv2.INTER_AREA) for x in reg8]
        g *= 0.5
    shift = _robust_shift(*reg8)
    b8 = np.clip(b + 0.5, 0, 255).astype(np.uint8)
    if shift is not None:
        dx, dy = shift[0] * f / g, shift[1] * f / g
    else:
        try:
            win = cv2.createHanningWindow((w, h), cv2.CV_32F)
            (dx, dy), response = cv2.phaseCorrelate(a, b, win)
        except cv2.error as exc:
            return fail(f"phase correlation failed: {_short(exc)}")
        if not (math.isfinite(dx) and math.isfinite(dy)):
            return fail("phase correlation failed: non-finite shift")
    lights = light_mask(b8)
    mask = None if lights is None else (~lights).astype(np.uint8)

    motion = ECC_MOTION[model]
    if motion == cv2.MOTION_HOMOGRAPHY:
        warp = np.eye(3, dtype=np.float32)
    else:
        warp = np.eye(2, 3, dtype=np.float32)
    warp[0, 2], warp[1, 2] = dx, dy
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(max_iterations), float(eps))
    def registered() -> MotionFit:  # the registered shift, standing on its own
        shifted = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])
        return MotionFit(_unscale(shifted, f), empty, "", float("nan"))

    try:
        cc, warp = cv2.findTransformECC(a, b, warp, motion, criteria, mask, int(gauss_filter))
    except cv2.error as exc:
        if shift is not None:
            return registered()
        return fail(f"ECC did not converge: {_short(exc)}")
    W = np.eye(3)
    W[: warp.shape[0], :] = warp
    if not np.isfinite(W).all() or not math.isfinite(cc):
        return fail("ECC did not converge: non-finite warp")
    if cc < MIN_CORRELATION:
        if shift is not None:
            return registered()  # noise swamps the correlation (a dark frame)
        return fail(f"ECC correlation too low: {cc:.2f} < {MIN_CORRELATION}")
    if shift is not None:
        centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
        moved = W @ centre
        if moved[2] <= 1e-9 or math.hypot(moved[0] / moved[2] - centre[0] - dx,
                                          moved[1] / moved[2] - centre[1] - dy) > ECC_DRIFT:
            # ECC wandered off the registered shift (to a lamp's glow, or a
            # repeating texture's next period)
            return registered()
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


def _robust_shift(a8: np.ndarray, b8: np.ndarray) -> tuple[float, float] | None:
    """The shift of ``b8``'s content from ``a8``'s by the output-motion registration
    (saturated lights and their glow left out, noise low-passed), or None when its
    correlation peak is below :data:`TRUSTED_RESPONSE`."""
    from ..metrics import OutputMotion  # SciPy's FFT: only when a frame falls back

    om = OutputMotion(width=a8.shape[1])
    om.push(a8)
    shift = om.push(b8)
    return None if om.failed or om.last_response < TRUSTED_RESPONSE else shift


def _short(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    return (lines[-1] if lines else type(exc).__name__)[:160]
