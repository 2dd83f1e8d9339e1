"""``direct``: a channel that aligns whole frames instead of matching keypoints.

For frames with too little texture for keypoints (a cloudy sky, a white wall,
a dark frame) the motion is found from the intensities themselves:

1. both frames are high-passed (the frame minus a wide Gaussian blur), so a
   smooth brightness gradient or vignetting does not dominate and the faint
   texture drives the fit;
2. rotation and scale come from the Fourier-Mellin construction: the
   log-polar image of the windowed magnitude spectrum turns a rotation into a
   vertical and a zoom into a horizontal shift, which ``cv2.phaseCorrelate``
   finds (``cv2.warpPolar`` with ``WARP_POLAR_LOG``).  The spectrum cannot tell
   ``theta`` from ``theta + 180``; both, and no rotation, are tried;
3. the translation of each candidate comes from phase correlation of the
   de-rotated frame, and ECC (``cv2.findTransformECC``, Euclidean; affine when
   the spectrum shows a zoom) refines it coarse to fine; the candidate with the
   highest correlation wins (a turn over 20 degrees must win by a margin).

The channel returns a grid of virtual correspondences mapped by the found
motion, so the analyzer's robust fit and motion model apply unchanged;
:attr:`DirectChannel.last_correlation` holds the ECC correlation of the last
step (its quality).  :func:`align_frames` is the same estimate as a function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..config import ChannelConfig
from ..types import Correspondences
from ._base import CHANNELS, as_gray

__all__ = ["DirectChannel", "DirectEstimate", "align_frames", "grid_correspondences", "MIN_CORRELATION"]

#: Final ECC correlation (of the high-passed frames) below this is a failure
#: (clean low-texture pairs align at 0.9 and more; dark, noisy pairs that
#: align at 0.5-0.75 are off by pixels).
MIN_CORRELATION = 0.75
#: A candidate turned by more than :data:`SMALL_TURN` degrees must beat the
#: unturned one's coarse correlation by this much: between video frames a small
#: turn is far likelier, and noise can favour a spurious large one.
TURN_MARGIN = 0.15
SMALL_TURN = 20.0
#: High-passed frames whose standard deviation is below this (grey levels) are
#: uniform.  The floor is low on purpose: a bare wall's compression grain and
#: specks (0.15 grey levels) align well, and noise alone fails the correlation
#: test instead.  Shading alone (no fine texture) is never aligned: a smooth
#: gradient cannot tell a shift along its contours.
MIN_TEXTURE = 0.05
#: Sigma (px at the analysis size) of the blur subtracted by the high-pass.
HIGHPASS_SIGMA = 6.0
#: Longest side of the coarsest level (rotation search and first ECC).
COARSE_SIDE = 160
#: A zoom larger than this (relative) found in the spectrum switches ECC to affine.
ZOOM_AFFINE = 0.02


@dataclass(frozen=True)
class DirectEstimate:
    """Result of :func:`align_frames`: ``matrix`` maps previous-frame points to current ones
    (None on failure), ``correlation`` the final ECC correlation, ``reason`` why it failed."""

    matrix: np.ndarray | None
    correlation: float = float("nan")
    reason: str = ""

    def __bool__(self) -> bool:
        return self.matrix is not None


def _highpass(g: np.ndarray, sigma: float) -> np.ndarray:
    f = g.astype(np.float32)
    return f - cv2.GaussianBlur(f, (0, 0), sigma)


def _pyramid(a: np.ndarray, coarse_side: int) -> list[np.ndarray]:
    levels = [a]
    while max(levels[-1].shape) > coarse_side and min(levels[-1].shape) >= 32:
        levels.append(cv2.pyrDown(levels[-1]))
    return levels


def _rescale(W: np.ndarray, f: float) -> np.ndarray:
    """Motion on images scaled by ``f`` from motion ``W`` (pixel centres kept)."""
    off = 0.5 * f - 0.5
    S = np.array([[f, 0.0, off], [0.0, f, off], [0.0, 0.0, 1.0]])
    return S @ W @ np.linalg.inv(S)


def _about_centre(theta_deg: float, scale: float, size) -> np.ndarray:
    w, h = size
    c = ((w - 1) / 2.0, (h - 1) / 2.0)
    M = np.eye(3)
    M[:2] = cv2.getRotationMatrix2D(c, -theta_deg, scale)
    return M


def _spectrum_rotation(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(theta_deg, scale) taking ``a`` to ``b`` from their log-polar magnitude spectra
    (theta modulo 180; positive theta turns +x towards +y)."""
    h, w = a.shape
    n = max(h, w)
    win = cv2.createHanningWindow((w, h), cv2.CV_32F)

    def logpolar(x):
        pad = np.zeros((n, n), np.float32)
        pad[(n - h) // 2:(n - h) // 2 + h, (n - w) // 2:(n - w) // 2 + w] = x * win
        mag = np.abs(np.fft.fftshift(np.fft.fft2(pad))).astype(np.float32)
        mag = np.log1p(mag)
        # emphasise mid frequencies: the DC peak says nothing about rotation
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
        r = np.hypot(xx - n / 2, yy - n / 2) / (n / 2)
        mag *= np.clip(r, 0, 1) ** 1.0
        return cv2.warpPolar(mag, (n, 360), (n / 2.0, n / 2.0), n / 2.0,
                             cv2.INTER_LINEAR | cv2.WARP_POLAR_LOG)

    pa, pb = logpolar(a), logpolar(b)
    (dr, da), _ = cv2.phaseCorrelate(pa, pb)
    theta = da * 360.0 / pa.shape[0]
    scale = math.exp(dr * math.log(n / 2.0) / pa.shape[1])
    return float(theta), float(scale)


def _wrap(deg: float) -> float:
    """``deg`` in (-180, 180]."""
    d = (deg + 180.0) % 360.0 - 180.0
    return 180.0 if d == -180.0 else d


def _half_turn(a: np.ndarray) -> np.ndarray:
    """``a`` turned by 180 degrees about its centre (exact: a flip of both axes)."""
    return np.ascontiguousarray(a[::-1, ::-1])


def _ecc(a, b, W, motion, iterations, gauss=5):
    warp = np.ascontiguousarray(W[:2], np.float32)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(iterations), 1e-5)
    try:
        cc, warp = cv2.findTransformECC(a, b, warp, motion, crit, None, gauss)
    except cv2.error:
        return None, -1.0
    M = np.eye(3)
    M[:2] = warp
    if not (np.isfinite(M).all() and math.isfinite(cc)):
        return None, -1.0
    return M, float(cc)


def align_frames(prev_gray: np.ndarray, gray: np.ndarray, *, highpass: float = HIGHPASS_SIGMA,
                 coarse_side: int = COARSE_SIDE, min_correlation: float = MIN_CORRELATION) -> DirectEstimate:
    """Motion taking ``prev_gray`` to ``gray`` (2-D, same shape), rotation of any angle.

    Returns a :class:`DirectEstimate` whose ``matrix`` (3x3, Euclidean, or
    affine when the frames differ by a zoom) maps previous-frame points to
    current-frame points in the frames' pixels; falsy with a reason when the
    frames are uniform or no candidate reaches ``min_correlation``.
    """
    if np.shape(prev_gray) != np.shape(gray):
        return DirectEstimate(None, reason=f"frame shapes differ {np.shape(prev_gray)} vs {np.shape(gray)}")
    a0, b0 = _highpass(prev_gray, highpass), _highpass(gray, highpass)
    texture = min(float(cv2.GaussianBlur(x, (0, 0), 1.0).std()) for x in (a0, b0))
    if texture < MIN_TEXTURE:
        return DirectEstimate(None, reason=f"uniform frame (high-pass contrast {texture:.2f} < {MIN_TEXTURE})")
    pa, pb = _pyramid(a0, coarse_side), _pyramid(b0, coarse_side)
    ca, cb = pa[-1], pb[-1]
    size_c = (ca.shape[1], ca.shape[0])
    theta, scale = _spectrum_rotation(ca, cb)
    zoom = abs(scale - 1.0) > ZOOM_AFFINE and 0.7 < scale < 1.4
    s = scale if zoom else 1.0
    motion = cv2.MOTION_AFFINE if zoom else cv2.MOTION_EUCLIDEAN
    win = cv2.createHanningWindow(size_c, cv2.CV_32F)
    best, best_cc, best_score = None, -1.0, -math.inf
    for th in dict.fromkeys((_wrap(theta), _wrap(theta + 180.0), 0.0)):
        # OpenCV's Euclidean ECC keeps its angle within +-90 degrees: a larger
        # turn is solved as an exact half turn of the previous frame plus the rest
        flip = abs(th) > 90.0
        src = _half_turn(ca) if flip else ca
        rest = _wrap(th - 180.0) if flip else th
        R = _about_centre(rest, s if th != 0.0 else 1.0, size_c)
        rot = cv2.warpAffine(src, R[:2], size_c, flags=cv2.INTER_LINEAR)
        (dx, dy), _ = cv2.phaseCorrelate(rot, cb, win)
        M0 = R.copy()
        M0[0, 2] += dx
        M0[1, 2] += dy
        M, cc = _ecc(src, cb, M0, motion if th != 0.0 else cv2.MOTION_EUCLIDEAN, 60, gauss=3)
        score = cc - (TURN_MARGIN if abs(th) > SMALL_TURN else 0.0)
        if M is not None and score > best_score:
            best, best_cc, best_score = (M, flip), cc, score
    if best is None:
        return DirectEstimate(None, reason="ECC did not converge")
    (M, flip), cc = best, best_cc
    # coarse to fine
    for lvl in range(len(pa) - 2, -1, -1):
        fa = pa[lvl].shape[1] / pa[lvl + 1].shape[1]
        M = _rescale(M, fa)
        src = _half_turn(pa[lvl]) if flip else pa[lvl]
        M2, cc2 = _ecc(src, pb[lvl], M, motion, 30 if lvl else 40, gauss=5)
        if M2 is None:
            return DirectEstimate(None, reason="ECC did not converge at full size")
        M, cc = M2, cc2
    if cc < min_correlation:
        return DirectEstimate(None, cc, f"ECC correlation too low: {cc:.2f} < {min_correlation}")
    if flip:
        h, w = a0.shape
        M = M @ np.array([[-1.0, 0.0, w - 1.0], [0.0, -1.0, h - 1.0], [0.0, 0.0, 1.0]])
    return DirectEstimate(M, cc)


def grid_correspondences(M: np.ndarray, size, cols: int = 8, rows: int = 6, inset: float = 0.1,
                         distance: float = 0.0) -> Correspondences:
    """Points of a ``cols`` x ``rows`` grid of a ``size`` = (w, h) frame and their images
    by ``M``, keeping pairs whose image lies inside the frame."""
    w, h = size
    xs = np.linspace(inset * (w - 1), (1 - inset) * (w - 1), cols)
    ys = np.linspace(inset * (h - 1), (1 - inset) * (h - 1), rows)
    gx, gy = np.meshgrid(xs, ys)
    src = np.column_stack([gx.ravel(), gy.ravel(), np.ones(gx.size)])
    dst = src @ np.asarray(M, np.float64).T
    dst = dst[:, :2] / dst[:, 2:3]
    inside = (dst[:, 0] >= 0) & (dst[:, 0] <= w - 1) & (dst[:, 1] >= 0) & (dst[:, 1] <= h - 1)
    src, dst = src[inside, :2], dst[inside]
    return Correspondences(src.astype(np.float32), dst.astype(np.float32), len(src),
                           np.full(len(src), distance, np.float32))


@CHANNELS.register("direct")
class DirectChannel:
    """Whole-frame alignment as a channel (see the module docstring).

    ``step`` returns grid correspondences of the found motion, or empty ones
    when the alignment failed (``last_reason`` says why).
    """

    name = "direct"

    def __init__(self, cfg: ChannelConfig | None = None):
        self.cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        self.reset()

    def __repr__(self) -> str:
        return "DirectChannel()"

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self.last_correlation = float("nan")
        self.last_reason = ""

    def step(self, gray: np.ndarray) -> Correspondences:
        g = as_gray(gray)
        prev, self._prev = self._prev, g.copy()
        self.last_correlation, self.last_reason = float("nan"), ""
        if prev is None or prev.shape != g.shape:
            return Correspondences.empty(0)
        est = align_frames(prev, g)
        self.last_correlation = est.correlation
        if not est:
            self.last_reason = est.reason
            return Correspondences.empty(0)
        return grid_correspondences(est.matrix, (g.shape[1], g.shape[0]),
                                    distance=1.0 - est.correlation)

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        self.reset()
        self.step(gray_a)
        return self.step(gray_b)
