"""Moving-average smoothing (python vidstab's trajectory smoothing).

vidstab smooths the cumulative trajectory with a rolling mean
(``bfill_rolling_mean``).  Its window trails the current frame, so a pan comes
out delayed by half the window.  Here the offline mean is centred, over
``2 * radius + 1`` frames, and it is truncated and renormalised at the ends of
the clip (vidstab back-fills the first frames instead).  Causal use truncates
the window at the lookahead, so ``causal(path, 0)`` is a trailing mean of
``radius + 1`` frames, like vidstab's.
"""

from __future__ import annotations

import numpy as np

from ._base import SMOOTHERS, Smoother, WindowStream
from .gaussian import _weighted_fn, window_smooth

__all__ = ["AverageSmoother"]


@SMOOTHERS.register("average")
class AverageSmoother(Smoother):
    """Box filter of ``2 * radius + 1`` frames."""

    name = "average"

    def _smooth(self, path):
        return window_smooth(path, np.ones(2 * self.radius + 1))

    def _stream(self, lookahead):
        r = self.radius
        return WindowStream(_weighted_fn(np.ones(2 * r + 1), r), r, min(r, lookahead), lookahead)
