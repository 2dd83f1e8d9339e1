"""One-dimensional running filters on NumPy/OpenCV alone.

They stand in for ``scipy.ndimage``'s ``minimum_filter1d``/``maximum_filter1d``
and ``correlate1d`` on the paths every run takes: importing ``scipy.ndimage``
costs about 0.3 s of start-up, a sixth of a short clip's whole run.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["running_extreme", "correlate"]


def running_extreme(values: np.ndarray, radius: int, *, below: bool) -> np.ndarray:
    """Running minimum (``below``) or maximum over ``+- radius`` samples, the ends repeated (1-D float64)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if radius <= 0 or len(v) == 0:
        return v.copy()
    op = cv2.erode if below else cv2.dilate
    return op(v[None, :], np.ones((1, 2 * int(radius) + 1), np.uint8), borderType=cv2.BORDER_REPLICATE)[0]


def correlate(values: np.ndarray, weights: np.ndarray, *, ends: str = "nearest") -> np.ndarray:
    """``out[i] = sum_k weights[k] * values[i + k - r]`` (1-D, odd-length ``weights``, r its half-length).

    ``ends``: ``"nearest"`` repeats the end samples beyond the ends,
    ``"zero"`` takes zeros there.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    r = (len(w) - 1) // 2
    if len(v) == 0:
        return v.copy()
    if ends == "nearest":
        return np.convolve(np.pad(v, r, mode="edge"), w[::-1], mode="valid")
    if ends == "zero":
        return np.convolve(v, w[::-1])[r:r + len(v)]
    raise ValueError(f"unknown ends {ends!r}")
