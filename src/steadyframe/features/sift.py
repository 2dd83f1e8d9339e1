"""``sift``: OpenCV SIFT keypoints (spread per ``cfg.spread``), L2-matched float descriptors."""

from __future__ import annotations

import cv2
import numpy as np

from ..types import Features
from ._base import CHANNELS, FeatureChannel, keypoints_to_arrays, select_keypoints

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
        kps = self._sift.detect(gray, None)
        if not kps:
            return self._empty_features()
        xy, s = keypoints_to_arrays(kps)
        h, w = gray.shape
        idx = select_keypoints(xy, s, (w, h), self.cfg)
        if idx.size == 0:
            return self._empty_features()
        kps, desc = self._sift.compute(gray, [kps[i] for i in idx])
        if desc is None or not kps:
            return self._empty_features()
        xy, s = keypoints_to_arrays(kps)
        return Features(xy, s, np.asarray(desc, np.float32), False)
