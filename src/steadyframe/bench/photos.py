"""Real photographs shipped inside scikit-image, used as synthetic scenes.

Only images that are real photographs (or scans) and that load offline from
the files installed with scikit-image are listed; drawings, binary masks,
charts and images that scikit-image downloads on demand are left out.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..types import InputError

__all__ = ["PHOTOS", "load_photo", "photo_path"]

# name -> file inside skimage/data (all ship with the wheel; no download).
_FILES = {
    "astronaut": "astronaut.png",
    "coffee": "coffee.png",
    "chelsea": "chelsea.png",
    "rocket": "rocket.jpg",
    "motorcycle_left": "motorcycle_left.png",
    "motorcycle_right": "motorcycle_right.png",
    "hubble_deep_field": "hubble_deep_field.jpg",
    "camera": "camera.png",
    "brick": "brick.png",
    "grass": "grass.png",
    "gravel": "gravel.png",
    "moon": "moon.png",
    "retina": "retina.jpg",
    "coins": "coins.png",
    "text": "text.png",
    "page": "page.png",
    "immunohistochemistry": "ihc.png",
    "cell": "cell.png",
}

#: Names accepted by :func:`load_photo` (real photographs only).
PHOTOS: tuple[str, ...] = tuple(_FILES)


def _data_dir() -> Path:
    import skimage.data

    return Path(skimage.data.__file__).resolve().parent


def photo_path(name: str) -> Path:
    """File of a named photograph inside the installed scikit-image."""
    try:
        return _data_dir() / _FILES[name]
    except KeyError:
        raise InputError(
            f"unknown photo {name!r}; choose one of {', '.join(PHOTOS)} or give an image path"
        ) from None


def _to_bgr(img: np.ndarray) -> np.ndarray:
    if img.dtype != np.uint8:
        if img.dtype == bool:
            img = img.astype(np.uint8) * 255
        elif np.issubdtype(img.dtype, np.integer):
            img = (img >> max(0, 8 * img.itemsize - 8)).astype(np.uint8)
        else:
            img = np.clip(np.asarray(img, np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.shape[2] == 1:
        img = cv2.cvtColor(img[:, :, 0], cv2.COLOR_GRAY2BGR)
    return np.ascontiguousarray(img)


def load_photo(name_or_path: str | os.PathLike) -> np.ndarray:
    """Load a photograph as an ``(H, W, 3)`` uint8 **BGR** array.

    ``name_or_path`` is one of :data:`PHOTOS` or the path of any image file
    OpenCV can read.  Raises :class:`~steadyframe.types.InputError` when it
    cannot be found or decoded.
    """
    s = os.fspath(name_or_path)
    if s in _FILES:
        path = photo_path(s)
    else:
        path = Path(s).expanduser()
        if not path.is_file():
            if os.sep not in s and "/" not in s and not path.suffix:
                raise InputError(
                    f"unknown photo {s!r}; choose one of {', '.join(PHOTOS)} or give an image path"
                )
            raise InputError(f"photo not found: {s}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise InputError(f"cannot read image: {path}")
    # cv2.imread already returns BGR / BGRA / grey.
    return _to_bgr(img)
