"""Saturated lights and their glow in a grey plane: what registrations leave out.

A lamp moving over a dark scene (or fixed to the camera over a scene that
shakes) is bright, smooth and moves on its own; measured or aligned with the
scene it wins, being the strongest structure there is.  :func:`light_mask`
finds it: the saturated pixels, and around them the glow whose local mean is
far above the frame's.  Only OpenCV and NumPy (imported by the analysis at
start-up).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["light_mask", "SATURATED", "LIGHT_MARGIN", "FLATTEN_SIGMA", "GLOW_RATIO", "GLOW_FLOOR"]

#: Luma (0-255) from which a pixel is taken for a light source: it is left
#: out, with :data:`LIGHT_MARGIN` px around it.
SATURATED = 250
#: Pixels around a saturated region left out with it (its glare edge).
LIGHT_MARGIN = 4
#: Sigma (px) of the local mean: the output-motion registration takes it off
#: each plane before its phase correlation (the whitened spectrum would
#: otherwise give a smooth blob of light, a lamp's glare or the pool it casts,
#: as much weight as the scene's texture), and the glow is judged on it.
FLATTEN_SIGMA = 6.0
#: A pixel whose local mean exceeds this multiple of the frame's median local
#: mean (and :data:`GLOW_FLOOR`) is in a light's glow, left out with it -- only
#: in frames that hold a saturated light.
GLOW_RATIO = 4.0
GLOW_FLOOR = 48.0


def light_mask(plane: np.ndarray, local: np.ndarray | None = None) -> np.ndarray | None:
    """Saturated lights in a uint8 ``plane`` and their glow, with a margin (bool), or None
    when the plane holds no saturated pixel.  ``local`` is the plane's local mean
    (Gaussian, :data:`FLATTEN_SIGMA`), computed when not given."""
    lights = plane >= SATURATED
    if not lights.any():
        return None
    if local is None:
        local = cv2.GaussianBlur(plane.astype(np.float32), (0, 0), FLATTEN_SIGMA, borderType=cv2.BORDER_REFLECT)
    glow = max(GLOW_RATIO * float(np.median(local[::4, ::4])), GLOW_FLOOR)
    lights |= local > glow
    k = 2 * LIGHT_MARGIN + 1
    return cv2.dilate(lights.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
