"""Seed 001's direct compensation chain: lock every frame to the first one.

Seed 001 warps each frame by the inverse of its motion to the previous,
already-stabilised frame.  Chaining these corrections aligns every frame to
frame 0, so the target camera path is constant, ``path[0]``.  This removes all
motion, intended pans included (the borders grow without bound on a pan).
The radius is ignored.
"""

from __future__ import annotations

import numpy as np

from ._base import SMOOTHERS, Smoother, SmootherStream

__all__ = ["LockSmoother"]


class _LockStream(SmootherStream):
    def __init__(self, lookahead: int):
        super().__init__(lookahead)
        self._first: np.ndarray | None = None
        self._next = 0  # next index to emit

    def push(self, p):
        v = self._accept(p)
        if self._first is None:
            self._first = v.copy()
        self.n_pushed += 1
        out = []
        while self._next <= self.n_pushed - 1 - self.lookahead:
            out.append((self._next, self._first.copy()))
            self._next += 1
        return out

    def flush(self):
        self._closed = True
        out = [(i, self._first.copy()) for i in range(self._next, self.n_pushed)]
        self._next = self.n_pushed
        return out


@SMOOTHERS.register("lock")
class LockSmoother(Smoother):
    """Constant path equal to the first frame's (full motion removal)."""

    name = "lock"
    _identity_at_zero = False

    @property
    def lag(self) -> int:
        return 0

    def _smooth(self, path):
        return np.repeat(path[:1], path.shape[0], axis=0)

    def _stream(self, lookahead):
        return _LockStream(lookahead)
