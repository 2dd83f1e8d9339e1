"""``sift``: OpenCV SIFT keypoints (spread per ``cfg.spread``), L2-matched float descriptors."""

from __future__ import annotations

import cv2
import numpy as np

from ..types import Features
from ._base import CHANNELS, FeatureChannel

__all__ = ["SiftChannel"]


@CHANNELS.register("sift")
class SiftChannel(FeatureChannel):
    name = "sift"
    binary = False
    descriptor_size = 128

    def __init__(self, cfg=None):
        super().__init__(cfg)
        self._sift = cv2.SIFT_create(nfeatures=0)

    def _detect(self, gray: np.ndarray) -> Features:
        return self._detect_and_describe(self._sift, gray)
