"""A tripod: the camera path held still at one reference frame.

The direct compensation chain of "Feature Matching-Based Algorithm: A
Comprehensive Comparative Analysis for Video Stabilization" warps each frame
by the inverse of its motion to the previous, already-stabilised frame;
chaining these corrections aligns every frame to frame 0, a constant target
path.  The same holds for any reference frame ``k``: the target path is
``path[k]`` on every frame, so each output frame shows what frame ``k``
showed (vid.stab's tripod mode).  All motion is removed, intended pans
included (the borders grow without bound on a pan).  The radius is ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..types import OptionError
from ._base import SMOOTHERS, Smoother, SmootherStream

__all__ = ["LockSmoother"]


class _LockStream(SmootherStream):
    """``out[t] = path[min(reference, t + lookahead)]``, the clip's last frame when it ends first."""

    def __init__(self, lookahead: int, reference: int):
        super().__init__(lookahead)
        self._reference = reference
        self._ref: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self._next = 0  # next index to emit

    def push(self, p):
        v = self._accept(p)
        if self.n_pushed == self._reference:
            self._ref = v.copy()
        self._last = v
        self.n_pushed += 1
        out = []
        while self._next <= self.n_pushed - 1 - self.lookahead:
            # the reference is known once the lookahead reaches it; before that, the latest sample seen
            out.append((self._next, (self._ref if self._ref is not None else v).copy()))
            self._next += 1
        return out

    def flush(self):
        self._closed = True
        target = self._ref if self._ref is not None else self._last
        out = [(i, target.copy()) for i in range(self._next, self.n_pushed)]
        self._next = self.n_pushed
        return out


@SMOOTHERS.register("lock")
@dataclass(frozen=True)
class LockSmoother(Smoother):
    """Constant path equal to frame ``reference``'s (full motion removal).

    Parameters
    ----------
    radius : int
        Ignored (kept for the common constructor).
    reference : int
        Index (from 0) of the frame every output frame is registered to; a
        clip shorter than that locks to its last frame.

    Offline, every frame gets ``path[reference]``.  With a bounded lookahead
    ``L``, frame ``t`` gets ``path[min(reference, t + L)]``: the reference
    itself once it is within reach, the latest frame seen before that; so
    ``lag`` is ``reference`` (a lookahead that large gives the offline result).
    """

    reference: int = 0

    name = "lock"
    #: The target path is held still: a border policy should cover all of it with its zoom rather than
    #: ease it towards a lightly smoothed path (which would let the camera drift off the reference).
    holds_still: ClassVar[bool] = True
    _identity_at_zero = False

    def __post_init__(self):
        super().__post_init__()
        r = self.reference
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not 0 <= r <= 10_000_000:
            raise OptionError(f"lock reference frame must be an int >= 0 (frames from 0), got {r!r}")
        object.__setattr__(self, "reference", int(r))

    @property
    def lag(self) -> int:
        return self.reference

    def _smooth(self, path):
        k = min(self.reference, path.shape[0] - 1)
        return np.repeat(path[k:k + 1], path.shape[0], axis=0)

    def _stream(self, lookahead):
        return _LockStream(lookahead, self.reference)
