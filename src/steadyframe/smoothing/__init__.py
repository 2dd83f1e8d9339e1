"""Camera-path smoothers.

A camera path is an ``(N, D)`` float64 array (row ``i``: the parameters of the
cumulative camera transform of frame ``i``); a smoother returns the smoothed
path of the same shape, columns treated independently.

Registered names (``SMOOTHERS.names()``): ``average``, ``gaussian``,
``kalman``, ``kalman-median``, ``l1`` (crop-constrained), ``l1-band``, ``lock``,
``median``, ``none``.

>>> import numpy as np
>>> path = np.cumsum(np.random.default_rng(0).normal(size=(120, 2)), axis=0)
>>> sm = make_smoother(SmoothConfig(method="gaussian", radius=15))
>>> smoothed = sm.smooth(path)                 # offline
>>> live = sm.causal(path, lookahead=5)        # out[t] uses path[:t + 6]
>>> st = sm.stream(5)                          # the same, sample by sample
>>> out = [o for p in path for o in st.push(p)] + st.flush()
>>> bool(np.allclose(np.stack([v for _, v in out]), live))
True
"""

from __future__ import annotations

from ..config import SmoothConfig
from ..types import OptionError
from ._base import SMOOTHERS, Smoother, SmootherStream, WindowStream
from .._registry import import_submodules

import_submodules(__name__)  # every module of this package registers its smoothers
from .average import AverageSmoother
from .gaussian import GaussianSmoother
from .identity import IdentitySmoother
from .kalman import KalmanSmoother
from .kalman_median import KalmanMedianSmoother
from .l1 import L1Smoother
from .l1_band import L1BandSmoother
from .lock import LockSmoother
from .median import MedianSmoother

__all__ = [
    "SMOOTHERS",
    "Smoother",
    "SmootherStream",
    "WindowStream",
    "make_smoother",
    "AverageSmoother",
    "GaussianSmoother",
    "IdentitySmoother",
    "KalmanSmoother",
    "KalmanMedianSmoother",
    "L1Smoother",
    "L1BandSmoother",
    "LockSmoother",
    "MedianSmoother",
]


def make_smoother(cfg: SmoothConfig) -> Smoother:
    """The smoother ``cfg.method`` with ``cfg.radius``.

    Raises :class:`OptionError` for an unknown method, or for an offline-only
    smoother (``l1``) combined with a finite ``cfg.lookahead``.
    """
    import dataclasses

    cls = SMOOTHERS.get(cfg.method)
    extra = {"reference": cfg.reference} if "reference" in {f.name for f in dataclasses.fields(cls)} else {}
    sm = cls(radius=cfg.radius, **extra)
    if sm.requires_offline and cfg.lookahead is not None:
        raise OptionError(f"{cfg.method} smoother is offline only; "
                          f"set lookahead to None (got {cfg.lookahead})")
    return sm
