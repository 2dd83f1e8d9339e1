"""Frame compensation: warping frames by their corrections, and crop zooms.

Conventions (see :mod:`steadyframe.types`): a correction ``W[i]`` is a 3x3
float64 matrix mapping pixels of input frame ``i`` to output frame ``i``;
pixel centres sit at integer coordinates, so a ``w x h`` frame covers the
rectangle ``[-0.5, w - 0.5] x [-0.5, h - 0.5]`` and its centre is
``((w - 1) / 2, (h - 1) / 2)``.

Warp border modes (:data:`BORDERS`): ``black`` (constant 0), ``replicate``,
``reflect`` (mirror without repeating the edge pixel); ``crop`` and
``adaptive`` sample with ``replicate`` once the caller has composed their zoom
(:func:`crop_zooms`) into the correction.  The policies themselves, with the
zoom they choose, live in :mod:`steadyframe.render`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .types import OptionError

__all__ = ["BORDERS", "warp_frame", "warp_i420", "chroma_matrix", "zoom_matrix", "required_zoom", "linear_scale",
           "crop_zooms"]

BORDERS: tuple[str, ...] = ("black", "replicate", "reflect", "crop", "adaptive")

_CV_BORDER = {
    "black": cv2.BORDER_CONSTANT,
    "replicate": cv2.BORDER_REPLICATE,
    "reflect": cv2.BORDER_REFLECT_101,
    "crop": cv2.BORDER_REPLICATE,
    "adaptive": cv2.BORDER_REPLICATE,
}


def _border(border: str) -> int:
    try:
        return _CV_BORDER[border]
    except KeyError:
        raise OptionError(f"unknown border policy {border!r}; choose one of: {', '.join(BORDERS)}") from None


#: Interpolations of the warp by name.
INTERPOLATIONS = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


def warp_frame(frame: np.ndarray, matrix, border: str = "black", out: np.ndarray | None = None, *,
               fill: float = 0, interpolation: str = "linear") -> np.ndarray:
    """``frame`` resampled so that input pixel ``x`` lands on output ``matrix @ x``.

    Bilinear interpolation (``interpolation``: ``nearest``, ``linear`` or
    ``cubic``); the output has the input's size and dtype; ``fill``
    is the value of uncovered pixels with ``border="black"``.
    ``cv2.warpAffine`` is used when the matrix's last row is ``[0, 0, 1]``
    (up to a common factor), ``cv2.warpPerspective`` otherwise.  ``out``, when
    given, must have the frame's shape and dtype and receives the result.
    """
    M = np.asarray(matrix, dtype=np.float64)
    if M.shape == (2, 3):
        M = np.vstack([M, [0.0, 0.0, 1.0]])
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise ValueError(f"warp matrix must be a finite 3x3 (or 2x3) array, got shape {M.shape}")
    if frame.ndim not in (2, 3):
        raise ValueError(f"frame must be (h, w) or (h, w, c), got shape {frame.shape}")
    shape = frame.shape
    h, w = shape[:2]
    if out is not None and (out.shape != frame.shape or out.dtype != frame.dtype):
        raise ValueError(f"out must be {frame.shape} {frame.dtype}, got {out.shape} {out.dtype}")
    mode = _border(border)
    if mode == cv2.BORDER_REFLECT_101:
        # OpenCV's reflect path in warpAffine is ~3x slower than the others:
        # pad by the margin the warp actually reaches, then warp with replicate.
        frame, M = _reflect_pad(frame, M)
        mode = cv2.BORDER_REPLICATE
    try:
        flags = INTERPOLATIONS[interpolation]
    except KeyError:
        raise OptionError(f"unknown interpolation {interpolation!r}; choose one of: "
                          f"{', '.join(INTERPOLATIONS)}") from None
    kw = dict(flags=flags, borderMode=mode, borderValue=fill)
    scale = max(abs(M[2, 0]), abs(M[2, 1]))
    if scale <= 1e-12 * max(1.0, abs(M[2, 2])) and M[2, 2] != 0:
        res = cv2.warpAffine(frame, M[:2] / M[2, 2], (w, h), dst=out, **kw)
    else:
        res = cv2.warpPerspective(frame, M, (w, h), dst=out, **kw)
    if out is not None:
        if res is not out:  # pragma: no cover - OpenCV reallocated
            out[...] = res.reshape(out.shape)
        return out
    return res if res.shape == shape else res.reshape(shape)


#: Chroma sample position of 4:2:0 video in luma pixels (H.264's default
#: "left" siting: co-sited with even luma columns, midway between luma rows).
_CHROMA_SITE = (0.0, 0.5)


def chroma_matrix(matrix) -> np.ndarray:
    """The 3x3 warp of the 4:2:0 chroma planes that matches ``matrix`` on luma.

    A chroma sample at ``(u, v)`` sits at luma position ``(2u + ox, 2v + oy)``
    (:data:`_CHROMA_SITE`), so the chroma warp is ``A^-1 @ matrix @ A`` with
    ``A`` that map.
    """
    ox, oy = _CHROMA_SITE
    A = np.array([[2.0, 0.0, ox], [0.0, 2.0, oy], [0.0, 0.0, 1.0]])
    A_inv = np.array([[0.5, 0.0, -ox / 2], [0.0, 0.5, -oy / 2], [0.0, 0.0, 1.0]])
    M = np.asarray(matrix, dtype=np.float64)
    if M.shape == (2, 3):
        M = np.vstack([M, [0.0, 0.0, 1.0]])
    return A_inv @ M @ A


def warp_i420(yuv: np.ndarray, matrix, border: str = "black", out: np.ndarray | None = None, *,
              interpolation: str = "linear") -> np.ndarray:
    """Packed I420 planes ``(H * 3 // 2, W)`` warped as :func:`warp_frame` warps BGR.

    Luma is warped by ``matrix`` and each chroma plane by
    :func:`chroma_matrix` (bilinear when luma is bicubic); ``black`` borders
    are video black (Y 16, U = V = 128, limited range).  ``H`` and ``W`` must be even.  The result decodes to what
    warping the BGR picture gives, up to chroma resampling.
    """
    if yuv.ndim != 2 or (2 * yuv.shape[0]) % 3 or yuv.shape[1] % 2 or (2 * yuv.shape[0] // 3) % 2:
        raise ValueError(f"expected packed I420 planes (H*3/2, W) with even H and W, got {yuv.shape}")
    h, w = yuv.shape[0] * 2 // 3, yuv.shape[1]
    if out is None:
        out = np.empty_like(yuv)
    elif out.shape != yuv.shape or out.dtype != yuv.dtype or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous {yuv.shape} {yuv.dtype} array, got {out.shape} {out.dtype}")
    warp_frame(yuv[:h], matrix, border, out[:h], fill=16, interpolation=interpolation)
    Mc = chroma_matrix(matrix)
    # the half-resolution chroma planes carry little detail: bicubic there costs time for no visible gain
    interpolation = detail_interpolation(interpolation)
    src_flat = np.ascontiguousarray(yuv).reshape(-1)
    dst_flat = out.reshape(-1)  # a view: ``out`` is C-contiguous (empty_like, or checked below)
    n = (h // 2) * (w // 2)
    for k in range(2):
        lo = h * w + k * n
        plane = src_flat[lo:lo + n].reshape(h // 2, w // 2)
        warp_frame(plane, Mc, border, dst_flat[lo:lo + n].reshape(h // 2, w // 2), fill=128,
                   interpolation=interpolation)
    return out


def _reflect_pad(frame: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame padded by reflection where the output samples outside it, and the matrix."""
    h, w = frame.shape[:2]
    try:
        Minv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return frame, M
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float)
    src = corners @ Minv.T
    if np.any(src[:, 2] <= 0):  # the output reaches the horizon: pad all we can
        mx, my = w - 1, h - 1
    else:
        xy = src[:, :2] / src[:, 2:]
        mx = int(np.ceil(max(0.0, -xy[:, 0].min(), xy[:, 0].max() - (w - 1)))) + 2
        my = int(np.ceil(max(0.0, -xy[:, 1].min(), xy[:, 1].max() - (h - 1)))) + 2
        mx, my = min(mx, w - 1), min(my, h - 1)
    if mx <= 2 and my <= 2:
        mx = my = 2
    padded = cv2.copyMakeBorder(frame, my, my, mx, mx, cv2.BORDER_REFLECT_101)
    T = np.array([[1.0, 0.0, -mx], [0.0, 1.0, -my], [0.0, 0.0, 1.0]])
    return padded.reshape(padded.shape[:2] + frame.shape[2:]), M @ T


def zoom_matrix(scale: float, size: tuple[int, int]) -> np.ndarray:
    """3x3 zoom by ``scale`` about the centre of a ``size = (w, h)`` frame."""
    w, h = size
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    s = float(scale)
    return np.array([[s, 0.0, cx * (1.0 - s)],
                     [0.0, s, cy * (1.0 - s)],
                     [0.0, 0.0, 1.0]])


def detail_interpolation(interpolation: str) -> str:
    """The interpolation for picture parts that carry little detail (chroma, filled bands): bicubic becomes bilinear."""
    return "linear" if interpolation == "cubic" else interpolation


def linear_scale(corrections) -> np.ndarray:
    """Per correction (N, 3, 3), the zoom it applies: ``sqrt(|det|)`` of its normalised linear part (N,)."""
    W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
    W = W / W[:, 2:3, 2:3]
    return np.sqrt(np.abs(np.linalg.det(W[:, :2, :2])))


def required_zoom(corrections, size: tuple[int, int]) -> np.ndarray:
    """Smallest zoom ``s >= 1`` per frame so that no border shows, (N,).

    The output rectangle ``[-0.5, w-0.5] x [-0.5, h-0.5]``, shrunk about the
    centre by ``1/s`` and mapped back through ``corrections[i]^-1``, must lie
    inside the input rectangle.  Closed form: with ``t = 1/s`` a corner maps
    to ``(p + t q)`` in homogeneous coordinates (``p`` the image of the centre,
    ``q`` of the corner offset), so each side of the input rectangle and the
    positivity of the homogeneous coordinate give one linear inequality
    ``alpha + beta t >= 0``; the largest admissible ``t <= 1`` is exact for
    affine and perspective corrections (a projective image of a rectangle is
    inside a convex region iff its corners are).  ``inf`` when even a tiny
    zoom cannot help (the centre maps outside the input frame).
    """
    W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
    w, h = size
    n = W.shape[0]
    if n == 0:
        return np.zeros(0)
    Winv = np.linalg.inv(W)
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    hx, hy = w / 2.0, h / 2.0
    p = Winv @ np.array([cx, cy, 1.0])                                   # (N, 3)
    d = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [-hx, hy, 0.0], [hx, hy, 0.0]])
    q = np.einsum("nij,kj->nki", Winv, d)                                # (N, 4, 3)
    sign = np.where(p[:, 2] < 0, -1.0, 1.0)
    p = p * sign[:, None]
    q = q * sign[:, None, None]
    lo_x, hi_x, lo_y, hi_y = -0.5, w - 0.5, -0.5, h - 0.5
    P = p[:, None, :]
    alpha = np.stack([P[..., 0] - lo_x * P[..., 2], hi_x * P[..., 2] - P[..., 0],
                      P[..., 1] - lo_y * P[..., 2], hi_y * P[..., 2] - P[..., 1],
                      P[..., 2] - 1e-9 * np.abs(P[..., 2])], -1)
    alpha = np.broadcast_to(alpha, (n, 4, 5))
    beta = np.stack([q[..., 0] - lo_x * q[..., 2], hi_x * q[..., 2] - q[..., 0],
                     q[..., 1] - lo_y * q[..., 2], hi_y * q[..., 2] - q[..., 1],
                     q[..., 2]], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        tmax = np.where(beta < 0, alpha / -beta, np.inf).min(axis=(1, 2))
    tmax = np.minimum(tmax, 1.0)
    bad = (alpha <= 0).any(axis=(1, 2)) | (p[:, 2] <= 0) | ~(tmax > 0)
    with np.errstate(divide="ignore"):
        s = 1.0 / tmax
    s[bad] = np.inf
    return s


def crop_zooms(corrections, size: tuple[int, int], *, mode: str = "crop",
               max_zoom: float = 1.5, radius: int = 15) -> np.ndarray:
    """Per-frame zoom to compose with the corrections for ``crop``/``adaptive``.

    ``crop``: one fixed zoom for the whole clip, the largest requirement of
    :func:`required_zoom`.  ``adaptive``: a smoothly varying zoom -- the running
    maximum of the requirement over ``+- radius`` frames, smoothed by a
    Gaussian (sigma ``radius / 2``, truncated at ``+- radius``, which keeps it at
    or above the requirement), then the maximum with the requirement.

    Both are clipped to ``[1, max_zoom]``.  Where a frame needs more than
    ``max_zoom`` the clipped zoom is not enough and borders show on that frame
    (filled by replication when warping with ``border="crop"``/``"adaptive"``).
    """
    if mode not in ("crop", "adaptive"):
        raise OptionError(f"unknown crop mode {mode!r}; choose one of: adaptive, crop")
    if not max_zoom >= 1.0:
        raise OptionError(f"max zoom must be >= 1, got {max_zoom}")
    req = np.minimum(required_zoom(corrections, size), max_zoom)
    n = req.shape[0]
    if n == 0:
        return req
    if mode == "crop":
        return np.full(n, req.max())
    r = int(radius)
    if r <= 0:
        return req
    from ._filters import correlate, running_extreme

    run = running_extreme(req, r, below=False)
    k = np.arange(-r, r + 1, dtype=np.float64)
    wts = np.exp(-0.5 * (k / (r / 2.0)) ** 2)
    num = correlate(run, wts, ends="zero")
    den = correlate(np.ones(n), wts, ends="zero")
    z = np.maximum(num / den, req)
    return np.clip(z, 1.0, max_zoom)
