"""``orb``: the mine-rescue paper's improved ORB channel.

Detects several times more FAST/Harris candidates than are kept (low FAST
threshold), spreads them over the frame (``cfg.spread``: grid cells or
adaptive non-maximal suppression, after border removal), then computes rotated
BRIEF descriptors for the kept keypoints only.  Matching is by Hamming distance;
each match is then refined to sub-pixel accuracy by a small Lucas-Kanade step
(:attr:`FeatureChannel.refine_window`), since FAST corners lie on whole pixels
of their pyramid level.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..types import Features
from ._base import CHANNELS, FeatureChannel

__all__ = ["OrbChannel"]

#: Candidates detected per kept keypoint.
OVERSAMPLE = 4
#: FAST threshold for candidates (OpenCV's default is 20).
FAST_THRESHOLD = 7


@CHANNELS.register("orb")
class OrbChannel(FeatureChannel):
    name = "orb"
    binary = True
    descriptor_size = 32
    # FAST corners sit on whole pixels of their pyramid level; a small LK step
    # makes the matches sub-pixel (mean corner error 0.44 -> ~0.05 px on the test photo).
    refine_window = 9

    def __init__(self, cfg=None):
        super().__init__(cfg)
        n = int(min(OVERSAMPLE * self.cfg.max_keypoints, 100_000))
        self._orb = cv2.ORB_create(nfeatures=n, scaleFactor=1.2, nlevels=8,
                                   fastThreshold=FAST_THRESHOLD)

    def _detect(self, gray: np.ndarray) -> Features:
        return self._detect_and_describe(self._orb, gray)
