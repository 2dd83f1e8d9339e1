"""the aerial-surveillance paper: Kalman filtering, then a median filter to refine the result.

Offline: the ``kalman`` RTS smoother of the radius, then the ``median`` filter
of the same radius (window ``2 * radius + 1``) over its output.

Causal with lookahead ``L``: the lookahead is split between the stages -- the
median gets ``h = min(radius, L // 2)`` future frames (window
``[t - radius, t + h]``) and the Kalman stage gets ``L - h``, so ``out[t]``
depends only on ``path[:t + L + 1]``.  With ``L = 0`` this is the forward
Kalman filter followed by a trailing median, which delays a pan by about
``radius / 2`` frames; prefer ``kalman`` for zero-lookahead live use.
"""

from __future__ import annotations

from ._base import SMOOTHERS, Smoother, SmootherStream, WindowStream
from .kalman import KalmanSmoother
from .median import _median_fn, median_filter

__all__ = ["KalmanMedianSmoother"]


class _ChainStream(SmootherStream):
    def __init__(self, first: SmootherStream, second: SmootherStream, lookahead: int):
        super().__init__(lookahead)
        self._a, self._b = first, second

    def push(self, p):
        self._accept(p)
        self.n_pushed += 1
        out = []
        for _, v in self._a.push(p):
            out += self._b.push(v)
        return out

    def flush(self):
        if self._closed:
            return []
        self._closed = True
        out = []
        for _, v in self._a.flush():
            out += self._b.push(v)
        return out + self._b.flush()


@SMOOTHERS.register("kalman-median")
class KalmanMedianSmoother(Smoother):
    """Kalman smoother followed by a running median of the same radius."""

    name = "kalman-median"

    @property
    def lag(self) -> None:
        return None

    def _smooth(self, path):
        return median_filter(KalmanSmoother(self.radius).smooth(path), self.radius)

    def _stream(self, lookahead):
        r = self.radius
        h = min(r, lookahead // 2)
        first = KalmanSmoother(r).stream(lookahead - h)
        second = WindowStream(_median_fn(r, h), r, h, h)
        return _ChainStream(first, second, lookahead)
