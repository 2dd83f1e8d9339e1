"""Input checking, grayscale conversion and valid-region masks shared by the metrics."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import cv2
import numpy as np
from scipy import ndimage

from ..types import InputError

__all__ = ["valid_mask", "black_border_fraction", "content_region", "ERODE_PX"]

#: Pixels given up next to a border by :func:`content_region` (the outline of a
#: fill, and the pixels a warp blended with it, must not count as picture).
ERODE_PX = 3

#: ITU-R BT.601 luma weights in channel order B, G, R: colour frames are BGR,
#: the order :mod:`steadyframe.io` yields (``Y = 0.299 R + 0.587 G + 0.114 B``).
LUMA_WEIGHTS = np.array([0.114, 0.587, 0.299])


def as_frame(frame, name: str = "frame") -> np.ndarray:
    """Return ``frame`` as an (H, W) or (H, W, 3) array (H, W, 1 is squeezed).

    Objects with an ``image`` array attribute (``steadyframe.io.Frame``) are
    unwrapped.
    """
    if frame is None:
        raise InputError(f"{name} is None")
    if not isinstance(frame, np.ndarray) and isinstance(getattr(frame, "image", None), np.ndarray):
        frame = frame.image
    arr = np.asarray(frame)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise InputError(f"{name} must be an (H, W) or (H, W, 3) image, got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InputError(f"{name} has non-numeric dtype {arr.dtype}")
    return arr


def check_pair(a, b, names=("a", "b")) -> tuple[np.ndarray, np.ndarray]:
    """Both frames as arrays of the same shape, else InputError."""
    a = as_frame(a, names[0])
    b = as_frame(b, names[1])
    if a.shape != b.shape:
        raise InputError(f"frames differ in size: {names[0]} is {_size(a)}, "
                         f"{names[1]} is {_size(b)}")
    return a, b


def _size(arr: np.ndarray) -> str:
    s = f"{arr.shape[1]}x{arr.shape[0]}"
    return s + (f"x{arr.shape[2]}" if arr.ndim == 3 else "")


def size_str(arr: np.ndarray) -> str:
    """``WxH`` (``WxHx3`` for colour) for messages."""
    return _size(arr)


def luma(frame: np.ndarray) -> np.ndarray:
    """float64 (H, W) luma (BT.601 weights on BGR; gray frames unchanged)."""
    f = frame.astype(np.float64, copy=False)
    if f.ndim == 3:
        return f @ LUMA_WEIGHTS
    return f


def luma_u8(frame: np.ndarray) -> np.ndarray:
    """uint8 luma on the 0-255 scale (rounded and clipped), for Canny / SIFT."""
    if frame.dtype == np.uint8:
        if frame.ndim == 3:
            return cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_BGR2GRAY)
        return frame
    return np.clip(np.rint(luma(frame)), 0, 255).astype(np.uint8)


def check_mask(mask, shape: tuple[int, ...], name: str = "mask") -> np.ndarray:
    """Boolean (H, W) mask matching a frame of ``shape``; must select a pixel."""
    m = np.asarray(mask)
    if m.ndim == 3 and m.shape[2] == 1:
        m = m[:, :, 0]
    if m.shape != tuple(shape[:2]):
        raise InputError(f"{name} is {m.shape[1] if m.ndim > 1 else '?'}x{m.shape[0]}, "
                         f"frame is {shape[1]}x{shape[0]}")
    m = m.astype(bool, copy=False)
    if not m.any():
        raise InputError(f"{name} selects no pixels")
    return m


def resolve_mask(mask, a: np.ndarray, b: np.ndarray | None = None,
                 threshold: float = 8) -> np.ndarray | None:
    """``None`` -> None; ``"auto"`` -> :func:`content_region` of the frames; array -> checked."""
    if mask is None:
        return None
    if isinstance(mask, str):
        if mask != "auto":
            raise InputError(f"mask must be None, 'auto' or a boolean array, got {mask!r}")
        m = content_region(a) if b is None else content_region(a, b)
        if not m.any():
            raise InputError("mask='auto' selects no pixels: frames are entirely border")
        return m
    return check_mask(mask, a.shape)


def content_region(*frames_or_masks, erode_px: int = ERODE_PX) -> np.ndarray:
    """Pixels that are picture in every one of the given frames, eroded.

    Each argument is a frame -- its border fill is found by
    :func:`steadyframe.metrics.border_mask` (flat, dark, edge-connected,
    border-shaped; robust to compression, not fooled by dark scenery) -- or an
    (H, W) bool validity mask used as given (True = picture, e.g. the
    renderer's coverage).  The intersection is eroded by ``erode_px`` pixels,
    from the frame's edges too, so that measures with a spatial support
    (Laplacian, Canny, SSIM windows) see neither a border's outline nor the
    frame's edge, and a picture measures the same with or without a border.

    Returns
    -------
    (H, W) bool
        True = measure here; may be all False (everything is border).
    """
    from ._border import border_mask

    if not frames_or_masks:
        raise InputError("content_region needs at least one frame or mask")
    out = None
    for i, x in enumerate(frames_or_masks):
        arr = np.asarray(x)
        if arr.dtype == bool and arr.ndim == 2:
            v = arr
        else:
            v = ~border_mask(as_frame(x, f"frame {i}"))
        if out is None:
            out = v.copy()
        elif v.shape != out.shape:
            raise InputError(f"content_region: argument {i} is {v.shape[1]}x{v.shape[0]}, "
                             f"argument 0 is {out.shape[1]}x{out.shape[0]}")
        else:
            out &= v
    if erode_px > 0:
        k = np.ones((2 * int(erode_px) + 1,) * 2, np.uint8)
        out = cv2.erode(out.astype(np.uint8), k, borderType=cv2.BORDER_CONSTANT,
                        borderValue=0) > 0
    return out


def valid_mask(frame, threshold: float = 8) -> np.ndarray:
    """Pixels that are image content, i.e. not part of a black border.

    A pixel is *border* when every channel is ``<= threshold`` (0-255 scale) and
    it is 4-connected, through such dark pixels, to the outer edge of the frame.
    Dark pixels enclosed by content (a black object inside the picture) stay
    valid; dark *content* touching the frame edge (night sky, shadow) is
    indistinguishable from fill and is counted as border.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) array
        Pixel values on the 0-255 scale.
    threshold : float
        Largest channel value still counted as black (default 8, which absorbs
        compression noise in the fill colour).

    Returns
    -------
    (H, W) bool
        True for content pixels, False for black-border pixels.
    """
    f = as_frame(frame)
    dark = f <= threshold if f.ndim == 2 else np.all(f <= threshold, axis=2)
    if not dark.any():
        return np.ones(dark.shape, bool)
    labels, n = ndimage.label(dark)  # 4-connectivity
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    border_labels = np.unique(edge[edge > 0])
    if border_labels.size == 0:
        return np.ones(dark.shape, bool)
    return ~np.isin(labels, border_labels)


def black_border_fraction(frame, threshold: float = 8) -> float:
    """Fraction of the frame covered by black border.

    Border pixels are defined as in :func:`valid_mask`: every channel
    ``<= threshold`` (0-255 scale) and 4-connected through such pixels to the
    frame edge.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) array
        Pixel values on the 0-255 scale.
    threshold : float
        Largest channel value counted as black (default 8).

    Returns
    -------
    float
        Border pixels / all pixels, in [0, 1]; 0 for a frame without border,
        1 for an all-black frame.
    """
    m = valid_mask(frame, threshold)
    return float(1.0 - m.mean())


def frame_stream(frames: Iterable, name: str = "frames") -> Iterator[np.ndarray]:
    """Yield checked frames, all of the first frame's shape (InputError otherwise)."""
    if isinstance(frames, np.ndarray) and (frames.ndim < 3 or
                                           (frames.ndim == 3 and frames.shape[2] == 3)):
        raise InputError(f"{name}: got a single {frames.shape} array; pass a sequence "
                         "of frames or an (N, H, W[, 3]) stack")
    first = None
    for i, fr in enumerate(frames):
        arr = as_frame(fr, f"{name}[{i}]")
        if first is None:
            first = arr
        elif arr.shape != first.shape:
            raise InputError(f"{name}[{i}] is {_size(arr)}, {name}[0] is {_size(first)}: "
                             "all frames must have the same size")
        yield arr


def need_two(count: int, name: str = "frames") -> None:
    if count < 2:
        raise InputError(f"{name}: needs at least 2 frames, got {count}")
