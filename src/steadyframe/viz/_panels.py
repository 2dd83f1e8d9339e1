"""Four-panel comparison frame (original, stabilized and their edge maps), as in
"Feature Matching-Based Algorithm: A Comprehensive Comparative Analysis for Video
Stabilization"."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["four_panel"]


def _edges(img: np.ndarray, low: int, high: int) -> np.ndarray:
    gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return cv2.cvtColor(cv2.Canny(gray, low, high), cv2.COLOR_GRAY2BGR)


def _label(img: np.ndarray, text: str) -> None:
    scale = max(0.35, img.shape[1] / 900.0)
    th = max(1, int(round(scale * 2)))
    cv2.putText(img, text, (6, int(18 * scale + 6)), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), th + 2, cv2.LINE_AA)
    cv2.putText(img, text, (6, int(18 * scale + 6)), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), th, cv2.LINE_AA)


def four_panel(original: np.ndarray, stabilized: np.ndarray, *, low: int = 100, high: int = 200) -> np.ndarray:
    """A frame of the same size as ``original`` with four half-size panels.

    Top: original | stabilized.  Bottom: Canny edge map of each (thresholds
    ``low``, ``high``), so residual motion shows as edges that move.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> a = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    >>> four_panel(a, a).shape
    (120, 160, 3)
    """
    h, w = original.shape[:2]
    hw, hh = w // 2, h // 2
    tiles = [original, stabilized, _edges(original, low, high), _edges(stabilized, low, high)]
    names = ["original", "stabilized", "edges (original)", "edges (stabilized)"]
    out = np.zeros((h, w, 3), np.uint8)
    for k, (tile, name) in enumerate(zip(tiles, names)):
        small = cv2.resize(tile, (hw, hh), interpolation=cv2.INTER_AREA)
        if small.ndim == 2:
            small = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
        _label(small, name)
        r, c = divmod(k, 2)
        out[r * hh:(r + 1) * hh, c * hw:(c + 1) * hw] = small
    return out
