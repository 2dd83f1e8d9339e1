"""``l1``: the L1-optimal camera path under the crop constraint.

Grundmann, Kwatra and Essa, "Auto-directed video stabilization with robust L1
optimal camera paths" (CVPR 2011); the program and its windows are in
:mod:`.l1_crop`.  Unlike the other smoothers this one plans corrections, not
a parameter path: it needs the inter-frame motions, the frame size and the
crop, which :class:`steadyframe.engine.PathFollower` gives it.  Offline it
solves the whole clip in overlapping windows; with a finite lookahead it runs
in the model-predictive form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..types import OptionError
from ._base import SMOOTHERS, Smoother
from .l1_crop import CropPathStream, crop_constrained_path

__all__ = ["L1Smoother"]


@SMOOTHERS.register("l1")
@dataclass(frozen=True)
class L1Smoother(Smoother):
    """Smoothest path (L1 of its first three derivatives) that keeps the crop window inside every frame.

    ``radius`` sets the automatic crop (see
    :func:`steadyframe.engine.auto_crop`) and the Gaussian path whose
    centre the crop is pulled towards among equally smooth paths.
    """

    window: int = 240
    overlap: int = 60

    name: ClassVar[str] = "l1"
    #: Plans corrections from motions (``corrections``/``correction_stream``), not a parameter path.
    plans_corrections: ClassVar[bool] = True

    def __post_init__(self):
        super().__post_init__()
        if self.window < 10 or not 4 <= self.overlap <= self.window // 2:
            raise OptionError(f"l1 window must be >= 10 frames and overlap in 4..window/2, "
                              f"got window={self.window}, overlap={self.overlap}")

    @property
    def lag(self) -> None:
        return None

    def corrections(self, motions: np.ndarray, size, *, crop: float, dof: str) -> np.ndarray:
        """Corrections (N, 3, 3), zoom by ``1 / crop`` included, for the whole clip's motions (N-1, 3, 3)."""
        return crop_constrained_path(motions, size, crop, dof=dof, window=self.window, overlap=self.overlap,
                                     reference_radius=self.radius)

    def correction_stream(self, size, *, crop: float, dof: str, lookahead: int) -> CropPathStream:
        """The same path frame by frame with ``lookahead`` future frames (model-predictive)."""
        return CropPathStream(size, crop, dof=dof, lookahead=lookahead, reference_radius=self.radius)

    def _smooth(self, path):
        raise OptionError("the l1 path plans corrections under the crop constraint: run it through "
                          "the stabilizer (smoother='l1'), or use 'l1-band' on a parameter path")

    def _stream(self, lookahead):
        return self._smooth(None)
