"""Frame builders shared by the metrics tests."""

import cv2
import numpy as np


def window(img, dx=0.0, dy=0.0, angle_deg=0.0, size=240):
    """A size x size view of img centred on its centre moved by (dx, dy), rotated."""
    h, w = img.shape[:2]
    c = ((w - 1) / 2.0, (h - 1) / 2.0)
    M = cv2.getRotationMatrix2D(c, angle_deg, 1.0)
    M[:, 2] += (dx, dy)
    warped = cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REFLECT)
    y0, x0 = (h - size) // 2, (w - size) // 2
    return warped[y0:y0 + size, x0:x0 + size]


def warp_about_centre(img, A):
    """img warped by the 2x2 linear map A about the frame centre (black fill)."""
    h, w = img.shape[:2]
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    M = np.zeros((2, 3))
    M[:, :2] = A
    M[:, 2] = c - np.asarray(A) @ c
    return cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
