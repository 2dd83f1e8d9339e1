"""Gaussian-weighted temporal smoothing (the mine-rescue paper, deep channel).

Weights ``exp(-k^2 / (2 sigma^2))`` with ``sigma = radius / 2`` over the window
``k = -radius .. radius``.  Near the ends of the clip (and, in causal use, at
the lookahead) the kernel is truncated to the samples that exist and the
smoothed value is the Gaussian-weighted *local linear* fit at the frame: where
the whole symmetric window exists that is exactly the weighted mean, and where
it is truncated the linear term removes the bias a plain renormalised mean
would have (which drags a pan towards the interior and lags it at the live
edge).  A linear pan is therefore reproduced exactly everywhere.
"""

from __future__ import annotations

import numpy as np

from .._filters import correlate
from ._base import SMOOTHERS, Smoother, WindowStream

__all__ = ["GaussianSmoother", "gaussian_weights", "window_smooth"]


def gaussian_weights(radius: int) -> np.ndarray:
    """Unnormalised weights for offsets ``-radius .. radius`` (sigma = radius/2)."""
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    if radius == 0:
        return np.ones(1)
    sigma = radius / 2.0
    return np.exp(-0.5 * (k / sigma) ** 2)


def _local_linear(s0, s1, s2, m0, m1):
    """Value at offset 0 of the weighted least-squares line through a window.

    ``s_j = sum w k^j`` and ``m_j = sum w k^j y`` over the window's offsets k.
    Falls back to the weighted mean when the window is too short for a line.
    """
    det = s0 * s2 - s1 * s1
    ok = det > 1e-9 * np.maximum(s0 * s2, 1e-300)
    safe = np.where(ok, det, 1.0)
    line = (s2 * m0 - s1 * m1) / safe
    return np.where(ok, line, m0 / s0)


def window_smooth(path: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Centred weighted local-linear smoothing, truncated at the ends (vectorised)."""
    r = (len(weights) - 1) // 2
    k = np.arange(-r, r + 1, dtype=np.float64)
    ones = np.ones(path.shape[0])

    def corr(x, w):
        # zero-padded correlation along axis 0, column by column
        x2 = x.reshape(len(x), -1)
        return np.stack([correlate(x2[:, j], w, ends="zero") for j in range(x2.shape[1])], axis=1).reshape(x.shape)

    s0, s1, s2 = corr(ones, weights), corr(ones, weights * k), corr(ones, weights * k * k)
    m0, m1 = corr(path, weights), corr(path, weights * k)
    return _local_linear(s0[:, None], s1[:, None], s2[:, None], m0, m1)


def _weighted_fn(weights: np.ndarray, radius: int):
    def fn(win: np.ndarray, pos: int) -> np.ndarray:
        w = weights[radius - pos: radius - pos + win.shape[0]]
        k = np.arange(win.shape[0], dtype=np.float64) - pos
        wk = w * k
        return _local_linear(w.sum(), wk.sum(), (wk * k).sum(), w @ win, wk @ win)

    return fn


@SMOOTHERS.register("gaussian")
class GaussianSmoother(Smoother):
    """Gaussian smoothing; causal use truncates the kernel at the lookahead."""

    name = "gaussian"

    def _smooth(self, path):
        return window_smooth(path, gaussian_weights(self.radius))

    def _stream(self, lookahead):
        r = self.radius
        return WindowStream(_weighted_fn(gaussian_weights(r), r), r, min(r, lookahead), lookahead)


def gaussian_corrections(motions: np.ndarray, size, radius: int) -> np.ndarray:
    """Corrections (N, 3, 3), input to output pixels, of the Gaussian path of ``radius`` through the
    camera path that inter-frame ``motions`` (N-1, 3, 3) make (no clamping, no zoom)."""
    from ..trajectory import accumulate, corrections, from_params, to_params

    C = accumulate(np.asarray(motions, dtype=np.float64).reshape(-1, 3, 3))
    P = to_params(C, size)
    return corrections(C, from_params(GaussianSmoother(radius=int(radius)).smooth(P), size))
