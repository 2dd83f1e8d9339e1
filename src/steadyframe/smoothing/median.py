"""Running-median smoothing over ``2 * radius + 1`` frames.

Removes isolated spikes (a failed motion estimate) while keeping steps.  Offline,
the path is extended past each end by point reflection about the end sample
(``2 p[0] - p[k]``), so a pan is not dragged towards the interior at the ends.  Causal use truncates it at the lookahead (window
``[t - radius, t + min(radius, lookahead)]``), so with a small lookahead a
pan comes out delayed by about ``(radius - lookahead) / 2`` frames.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ._base import SMOOTHERS, Smoother, WindowStream

__all__ = ["MedianSmoother", "median_filter"]


def _median_fn(radius: int, lookahead: int):
    """Window median that reflects about the clip's ends like :func:`median_filter`.

    A window cut short on the left is always cut by the clip's start; one cut
    on the right is cut by the clip's end only when the lookahead covers the
    radius (otherwise by the lookahead, and it stays truncated).
    """

    def fn(win: np.ndarray, pos: int) -> np.ndarray:
        n = win.shape[0]
        left = min(radius - pos, n - 1)
        right = min(radius - (n - 1 - pos), n - 1) if lookahead >= radius else 0
        parts = []
        if left > 0:
            parts.append(2 * win[0] - win[left:0:-1])
        parts.append(win)
        if right > 0:
            parts.append(2 * win[-1] - win[-2:-right - 2:-1])
        return np.median(np.concatenate(parts) if len(parts) > 1 else win, axis=0)

    return fn


def median_filter(path: np.ndarray, radius: int) -> np.ndarray:
    """Centred running median with windows clipped at the ends, (N, D)."""
    n = path.shape[0]
    if n < 2 or radius == 0:
        return path.copy()
    r = min(radius, n - 1)
    head = 2 * path[0] - path[r:0:-1]
    tail = 2 * path[-1] - path[-2:-r - 2:-1]
    ext = np.concatenate([head, path, tail])
    out = np.median(sliding_window_view(ext, 2 * r + 1, axis=0), axis=-1)
    return out


@SMOOTHERS.register("median")
class MedianSmoother(Smoother):
    """Running median."""

    name = "median"

    def _smooth(self, path):
        return median_filter(path, self.radius)

    def _stream(self, lookahead):
        r = self.radius
        return WindowStream(_median_fn(r, lookahead), r, min(r, lookahead), lookahead)
