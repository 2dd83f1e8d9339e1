"""Full-frame fill: the pixels a correction uncovers, taken from neighbouring frames.

After Matsushita et al., "Full-frame video stabilization with motion
inpainting" (PAMI 2006), in its simplest robust form: every neighbouring
frame ``j`` of output frame ``t`` is warped into the output by
``W_t @ C_t @ inv(C_j)`` (its own camera motion, known from the trajectory),
and each uncovered pixel takes the per-pixel median of the nearest frames in
time that cover it.  A moving object sits at a given place in only a few of
those frames, so the median leaves no ghost of it; the seam with the frame's
own picture is feathered over a few pixels; pixels no neighbour covers repeat
the nearest edge pixel.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from .warp import INTERPOLATIONS, detail_interpolation, warp_frame

__all__ = ["fill_uncovered", "coverage"]

#: Width in pixels over which the filled band blends into the frame's own picture.
FEATHER = 6


def coverage(size: tuple[int, int], matrix: np.ndarray, *, erode: int = 1) -> np.ndarray:
    """Boolean (h, w) mask of the output pixels that ``matrix`` fills from inside its source frame."""
    w, h = size
    ones = np.full((h, w), 255, np.uint8)
    m = warp_frame(ones, matrix, "black", interpolation="nearest")
    if erode > 0:  # bilinear samples within a pixel of the edge blend in the black outside
        m = cv2.erode(m, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return m > 0


def fill_uncovered(image: np.ndarray, correction: np.ndarray,
                   neighbours: Sequence[tuple[np.ndarray, np.ndarray]], *,
                   max_candidates: int = 5, feather: int = FEATHER,
                   interpolation: str = "linear", stats: dict | None = None) -> np.ndarray:
    """The output frame of BGR ``image`` under ``correction``, its uncovered pixels filled.

    ``stats``, when given, receives ``uncovered`` (fraction of the frame the
    correction uncovered) and ``unfilled`` (fraction no neighbour covered).

    Parameters
    ----------
    image : (h, w, 3) uint8
        The source frame ``t``.
    correction : (3, 3)
        Its correction (input pixels to output pixels).
    neighbours : sequence of (image_j, matrix_j)
        Other source frames with the matrix taking their pixels to output
        pixels of frame ``t``, nearest in time first.
    max_candidates : int
        How many covering neighbours the median takes per pixel.
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"unknown interpolation {interpolation!r}")
    h, w = image.shape[:2]
    out = warp_frame(image, correction, "black", interpolation=interpolation)
    # the filled band is mostly a thin edge: its neighbours are resampled bilinearly (bicubic would
    # cost several full-frame warps per output frame for detail the band's median does not keep)
    band_interp = detail_interpolation(interpolation)
    own = coverage((w, h), correction)
    holes = ~own
    if stats is not None:
        stats["uncovered"] = float(holes.mean())
        stats["unfilled"] = 0.0
    if not holes.any():
        return out
    ys, xs = np.nonzero(holes)
    n = len(ys)
    stack = np.zeros((max_candidates, n, image.shape[2]), np.float32)
    count = np.zeros(n, np.int32)
    # only the band's bounding box needs warping
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    T = np.array([[1.0, 0, x0], [0, 1.0, y0], [0, 0, 1.0]])
    Ti = np.linalg.inv(T)
    by, bx = ys - y0, xs - x0
    for img_j, M in neighbours:
        if (count >= max_candidates).all():
            break
        Mb = Ti @ np.asarray(M, dtype=np.float64)
        warped = cv2.warpPerspective(img_j, Mb, (int(x1 - x0), int(y1 - y0)), flags=INTERPOLATIONS[band_interp],
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        cov = cv2.warpPerspective(np.full(img_j.shape[:2], 255, np.uint8), Mb, (int(x1 - x0), int(y1 - y0)),
                                  flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        cov = cv2.erode(cov, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        take = (cov[by, bx] > 0) & (count < max_candidates)
        idx = np.nonzero(take)[0]
        stack[count[idx], idx] = warped[by[idx], bx[idx]]
        count[idx] += 1
    filled = np.empty((n, image.shape[2]), np.float32)
    for k in range(1, max_candidates + 1):
        sel = count == k
        if sel.any():
            filled[sel] = np.median(stack[:k, sel], axis=0)
    none = count == 0
    if stats is not None:
        stats["unfilled"] = float(none.sum()) / float(h * w)
    if none.any():  # the last resort: the frame's own edge, replicated
        rep = warp_frame(image, correction, "replicate", interpolation=band_interp)
        filled[none] = rep[ys[none], xs[none]]
    band = out.astype(np.float32)
    band[ys, xs] = filled
    if feather > 0:
        # blend the seam: inside the own picture, the weight of the own pixel rises over `feather` px
        dist = cv2.distanceTransform(own.astype(np.uint8), cv2.DIST_L2, 3)
        alpha = np.clip(dist / float(feather), 0.0, 1.0)[..., None]
        near = (alpha[..., 0] < 1.0) & own
        if near.any():
            # what the fill would be there: the same median, from the nearest neighbour's view
            img_j, M = neighbours[0] if neighbours else (image, correction)
            alt = warp_frame(img_j, M, "replicate", interpolation=band_interp).astype(np.float32)
            band[near] = alpha[near] * band[near] + (1.0 - alpha[near]) * alt[near]
    return np.clip(band + 0.5, 0, 255).astype(np.uint8)
