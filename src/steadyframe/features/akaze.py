"""``akaze``: OpenCV AKAZE keypoints (spread per ``cfg.spread``), Hamming-matched MLDB descriptors.

OpenCV 5 moved AKAZE to the contrib module (``cv2.xfeatures2d.AKAZE_create``);
OpenCV 4.x has ``cv2.AKAZE_create``.  :func:`akaze_factory` finds either.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..types import Features, OptionError
from ._base import CHANNELS, FeatureChannel, keypoints_to_arrays

__all__ = ["AkazeChannel", "akaze_factory"]


def akaze_factory():
    """OpenCV's AKAZE constructor: ``cv2.AKAZE_create`` (4.x) or ``cv2.xfeatures2d.AKAZE_create`` (5.x)."""
    create = getattr(cv2, "AKAZE_create", None)
    if create is None:
        create = getattr(getattr(cv2, "xfeatures2d", None), "AKAZE_create", None)
    if create is None:
        raise OptionError(
            "channel 'akaze' needs OpenCV's AKAZE (cv2.AKAZE_create or cv2.xfeatures2d.AKAZE_create); "
            "install opencv-contrib-python-headless")
    return create


@CHANNELS.register("akaze")
class AkazeChannel(FeatureChannel):
    name = "akaze"
    # AKAZE's keypoints sit on its scale-space grid; a small Lucas-Kanade step
    # halves the corner error of a homography fit (0.27 -> 0.13 px, measured).
    refine_window = 9
    binary = True
    descriptor_size = 61

    def __init__(self, cfg=None):
        super().__init__(cfg)
        self._akaze = akaze_factory()()

    def _detect(self, gray: np.ndarray) -> Features:
        # AKAZE builds its nonlinear scale space in every call, so describe all
        # keypoints at once and keep the spread subset afterwards.
        kps, desc = self._akaze.detectAndCompute(gray, None)
        if desc is None or not kps:
            return self._empty_features()
        idx = self._keep(kps, gray)
        if idx.size == 0:
            return self._empty_features()
        xy, s = keypoints_to_arrays(kps)
        return Features(xy[idx], s[idx], np.ascontiguousarray(desc[idx]), True)
