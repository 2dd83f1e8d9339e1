"""Which pixels of a third-party output are border fill, not picture.

A stabilizer that moves the picture leaves the uncovered part of the frame
filled with a constant (usually black).  After compression that fill is no
longer exact zeros, and dark picture content that touches the frame edge (a
shadow, a night sky) looks much like it.  :func:`border_mask` keeps as border
only pixels that are

1. **dark and flat**: luma ``<= dark`` and a local (5x5) standard deviation
   ``<= flat`` -- compression noise in a fill passes, texture does not;
2. **connected to the frame edge** through such pixels;
3. **shaped like a border**: outside the convex hull of the picture (the
   picture of a warped frame is a convex quadrilateral clipped by the frame),
   and what lies just inside the hull is picture, not more dark pixels (a
   dark region of the scene continues past the hull, a fill stops at it);
4. **consistent over time** (:class:`BorderTracker`): the fill level stays
   the one seen in earlier frames.

When an explicit validity mask is available (our own renderer knows which
output pixels it covered), use it instead: it is exact.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._common import as_frame, luma_u8

__all__ = ["border_mask", "BorderTracker", "BORDER_DARK", "BORDER_FLAT"]

#: Brightest luma (0-255) a compressed fill may have.
BORDER_DARK = 24
#: Largest local standard deviation (5x5 window, luma units) of a fill.
BORDER_FLAT = 3.0
#: Largest share of the band just inside the picture's hull (:data:`BAND` px from
#: its outline, judged along each stretch of it) that may be dark and flat; beyond
#: it the dark region is scenery and the pixels outside that stretch are picture.
DARK_EDGE_SHARE = 0.2
#: Inner and outer distance, px, of that band from the hull's outline.
BAND = (3, 8)
#: Half-length, px, of the stretch of outline over which the band is judged.
BAND_REACH = 12
#: How far the fill level may drift from earlier frames', luma units.
FILL_DRIFT = 6.0
#: Frames larger than this (longer side, px) are judged shrunk by an integer
#: factor, and the border grown by one shrunk pixel on the way back (memory and
#: time stay those of a frame of about this size).
WORK_SIDE = 1280


def _judge(y: np.ndarray, dark: float, flat: float, level: float | None,
           drift: float) -> np.ndarray:
    h, w = y.shape
    f = -(-max(h, w) // WORK_SIDE)
    if f <= 1:
        return _border_from(y, _candidates(y, dark, flat, level, drift), dark)
    small = cv2.resize(y[:h - h % f or h, :w - w % f or w], (w // f, h // f),
                       interpolation=cv2.INTER_AREA)
    b = _border_from(small, _candidates(small, dark, flat, level, drift), dark)
    b = cv2.dilate(b.astype(np.uint8), np.ones((3, 3), np.uint8))
    return cv2.resize(b, (w, h), interpolation=cv2.INTER_NEAREST) > 0


def _candidates(y: np.ndarray, dark: float, flat: float, level: float | None,
                drift: float) -> np.ndarray:
    f = y.astype(np.float32)
    mean = cv2.boxFilter(f, -1, (5, 5), borderType=cv2.BORDER_REPLICATE)
    sq = cv2.boxFilter(f * f, -1, (5, 5), borderType=cv2.BORDER_REPLICATE)
    var = sq - mean * mean
    cand = (y <= dark) & (var <= flat * flat)
    if level is not None:
        cand &= np.abs(f - level) <= drift
    return cand


def _edge_connected(cand: np.ndarray) -> np.ndarray:
    n, labels = cv2.connectedComponents(cand.astype(np.uint8), connectivity=4)
    if n <= 1:
        return np.zeros(cand.shape, bool)
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    keep = np.unique(edge[edge > 0])
    if keep.size == 0:
        return np.zeros(cand.shape, bool)
    lut = np.zeros(n, bool)
    lut[keep] = True
    return lut[labels]


def _border_from(y: np.ndarray, cand: np.ndarray, dark: float) -> np.ndarray:
    """Border pixels (bool) among the candidates, by the shape tests; maybe none."""
    h, w = y.shape
    edge_cand = _edge_connected(cand)
    if not edge_cand.any():
        return edge_cand
    # the picture, without specks of compression ringing inside the fill
    # (dark pixels right next to the flat fill are its compressed edge, not picture)
    fringe = (cv2.dilate(edge_cand.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0) & (y <= dark)
    content = cv2.morphologyEx((~(edge_cand | fringe)).astype(np.uint8), cv2.MORPH_OPEN,
                               np.ones((5, 5), np.uint8))
    contours, _ = cv2.findContours(content, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return np.ones((h, w), bool)            # nothing but fill
    hull = cv2.convexHull(np.concatenate(contours))
    inside = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(inside, hull, 1)
    outside = inside == 0
    if not (edge_cand & outside).any():
        return np.zeros((h, w), bool)
    # what lies just inside the picture's hull, next to each stretch of its outline:
    # picture (a fill stops there) or more of the same dark region (scenery that the
    # hull merely cut off) -- decided locally, so a fill beside dark scenery survives
    outline = np.full((h, w), 255, np.uint8)
    cv2.polylines(outline, [hull], True, 0, 1)
    dist, label = cv2.distanceTransformWithLabels(outline, cv2.DIST_L2, 3,
                                                  labelType=cv2.DIST_LABEL_PIXEL)
    band = (inside > 0) & (dist >= BAND[0]) & (dist <= BAND[1])
    k = (2 * BAND_REACH + 1,) * 2
    n_band = cv2.boxFilter(band.astype(np.float32), -1, k, normalize=False)
    n_dark = cv2.boxFilter((band & cand).astype(np.float32), -1, k, normalize=False)
    on_line = np.flatnonzero(outline.ravel() == 0)
    scenery_at = n_dark.ravel()[on_line] > DARK_EDGE_SHARE * np.maximum(n_band.ravel()[on_line], 1)
    scenery = np.concatenate([[False], scenery_at])[label]
    # accepted stretches: everything outside the hull is fill (ringing next to the
    # picture's edge included), as long as it is dark
    return outside & (y <= dark) & ~scenery


def border_mask(frame, *, dark: float = BORDER_DARK, flat: float = BORDER_FLAT,
                fill_level: float | None = None, drift: float = FILL_DRIFT) -> np.ndarray:
    """Border-fill pixels of one frame (True = fill), by the tests of the module docstring.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) array, 0-255 scale
    dark, flat : float
        Brightest luma and largest local standard deviation of a fill.
    fill_level : float, optional
        Fill luma seen in earlier frames; candidates farther than ``drift``
        from it are picture (used by :class:`BorderTracker`).

    Returns
    -------
    (H, W) bool
        True where the frame is border fill; all False when none is found
        (in particular when dark content touching the edge is scene).
    """
    return _judge(luma_u8(as_frame(frame)), dark, flat, fill_level, drift)


class BorderTracker:
    """Border masks of the frames of one video, consistent over time.

    ``push(frame)`` returns the frame's validity mask (True = picture).  The
    fill level (median luma of the border pixels) is carried from frame to
    frame: once a fill has been seen, dark pixels at a different level are
    picture.  With ``valid`` given to :meth:`push` (the renderer's own
    coverage) that mask is returned as it is.
    """

    def __init__(self, *, dark: float = BORDER_DARK, flat: float = BORDER_FLAT,
                 drift: float = FILL_DRIFT):
        self.dark, self.flat, self.drift = dark, flat, drift
        self.level: float | None = None

    def push(self, frame, valid=None) -> np.ndarray:
        """Validity mask (True = picture) of the next frame."""
        if valid is not None:
            return np.asarray(valid, bool)
        y = luma_u8(as_frame(frame))
        border = _judge(y, self.dark, self.flat, self.level, self.drift)
        if border.any():
            lvl = float(np.median(y[border]))
            self.level = lvl if self.level is None else 0.8 * self.level + 0.2 * lvl
        return ~border
