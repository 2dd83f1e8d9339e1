"""Per-frame-pair measures (MSE, PSNR, SSIM, edge density, sharpness) and their series."""

from __future__ import annotations

import math
from collections.abc import Iterable

import cv2
import numpy as np
from skimage.metrics import structural_similarity

from ..types import InputError
from ._common import (as_frame, check_pair, frame_stream, luma, luma_u8, need_two,
                      resolve_mask, size_str)

__all__ = [
    "PSNR_CAP",
    "SSIM_SIGMA",
    "SSIM_WIN",
    "mse",
    "psnr",
    "psnr_capped",
    "ssim",
    "edge_density",
    "sharpness",
    "interframe_series",
    "itf",
    "compare_series",
]

#: PSNR, in dB, that :func:`psnr_capped` substitutes for larger values and for the
#: infinite PSNR of identical frames (MSE = 0), so that averages stay finite.
#: 100 dB is an MSE of 6.5e-6 on the 0-255 scale: far below one quantisation step.
PSNR_CAP = 100.0

#: Standard deviation, in pixels, of the Gaussian SSIM window (Wang et al. 2004).
SSIM_SIGMA = 1.5
#: Side of the SSIM window in pixels: skimage truncates the Gaussian at 3.5 sigma,
#: radius int(3.5 * 1.5 + 0.5) = 5.
SSIM_WIN = 11
#: Frames with more pixels than this get their SSIM map in strips of rows (same
#: value, bounded memory: the whole-frame map of a 12-megapixel frame needs
#: about a dozen float64 images of its size).
SSIM_STRIP_PIXELS = 1 << 18


#: Frames with more pixels than this are handled in strips of :data:`STRIP_ROWS`
#: rows by the pixel-difference measures and the Laplacian variance (memory stays
#: that of a strip in float64, whatever the frame size).
STRIP_PIXELS = 1 << 20
STRIP_ROWS = 128


def sq_diff_sum(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None) -> tuple[float, int]:
    """Sum over the selected pixels of ``sum_c (a - b)^2``, and the pixel count.

    Computed in float64, over strips of :data:`STRIP_ROWS` rows for frames
    larger than :data:`STRIP_PIXELS`.
    """
    rows = a.shape[0] if a.shape[0] * a.shape[1] <= STRIP_PIXELS else STRIP_ROWS
    total, count = 0.0, 0
    for r0 in range(0, a.shape[0], rows):
        sl = slice(r0, r0 + rows)
        d = a[sl].astype(np.float64)
        d -= b[sl]
        d *= d
        if d.ndim == 3:
            d = d.sum(axis=2)
        if mask is None:
            total += float(d.sum())
            count += d.size
        else:
            m = mask[sl]
            total += float(d[m].sum())
            count += int(m.sum())
    return total, count


def _sq_err(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None) -> float:
    total, count = sq_diff_sum(a, b, mask)
    channels = a.shape[2] if a.ndim == 3 else 1
    return total / (count * channels)


def mse(a, b, mask=None) -> float:
    """Mean squared error between two frames.

    ``MSE = 1/(P*C) * sum_p sum_c (a[p, c] - b[p, c])**2`` over the P selected
    pixels and C channels (C = 1 for gray, 3 for colour), computed in float64.

    Parameters
    ----------
    a, b : (H, W) or (H, W, 3) array
        Frames of the same shape, any numeric dtype; values are used as they are.
    mask : None, "auto" or (H, W) bool array
        Pixels to include (True = include). ``"auto"`` keeps the picture of both
        frames, border fill excluded and eroded by 3 px (see
        :func:`content_region`). None uses every pixel.

    Returns
    -------
    float
        MSE in squared intensity units (0-255 scale for uint8: range [0, 65025]).
        0 for identical frames.

    Raises
    ------
    InputError
        Frames of different shape, a mask of the wrong size, or a mask that
        selects no pixel.
    """
    a, b = check_pair(a, b)
    return _sq_err(a, b, resolve_mask(mask, a, b))


def _psnr_from_mse(m: float, data_range: float) -> float:
    if m == 0.0:
        return math.inf
    return 10.0 * math.log10(data_range * data_range / m)


def psnr(a, b, data_range: float = 255, mask=None) -> float:
    """Peak signal-to-noise ratio between two frames.

    ``PSNR = 10 * log10(data_range**2 / MSE)`` with MSE as in :func:`mse`.

    Parameters
    ----------
    a, b : (H, W) or (H, W, 3) array
        Frames of the same shape.
    data_range : float
        Peak value, ``I_max`` (255 for 8-bit frames, 1.0 for floats in [0, 1]).
    mask : None, "auto" or (H, W) bool array
        As in :func:`mse`.

    Returns
    -------
    float
        PSNR in dB; ``math.inf`` for identical frames (MSE = 0). Any real value
        is possible in principle, for 8-bit frames it is >= 0 dB (MSE <= 255**2).
        Use :func:`psnr_capped` before averaging.
    """
    if not data_range > 0:
        raise InputError(f"data_range must be positive, got {data_range}")
    return _psnr_from_mse(mse(a, b, mask), float(data_range))


def psnr_capped(a, b, data_range: float = 255, mask=None, cap: float = PSNR_CAP) -> float:
    """PSNR limited to ``cap`` dB so that identical frames give a finite value.

    ``min(psnr(a, b, data_range, mask), cap)``; identical frames give ``cap``
    (default :data:`PSNR_CAP` = 100 dB).

    Returns
    -------
    float
        PSNR in dB, at most ``cap``.
    """
    return min(psnr(a, b, data_range, mask), float(cap))


def ssim(a, b, mask=None, data_range: float = 255) -> float:
    """Structural similarity (Wang et al. 2004) of the frames' luma.

    Colour frames are first converted to luma ``Y = 0.299 R + 0.587 G + 0.114 B``
    (float64, not rounded). The SSIM map is computed by
    ``skimage.metrics.structural_similarity`` with ``gaussian_weights=True``,
    ``sigma=1.5`` (an 11x11 Gaussian window), ``use_sample_covariance=False``,
    ``K1=0.01``, ``K2=0.03`` and the given ``data_range`` -- the settings of
    the original paper. Without a mask the result is skimage's mean SSIM (the
    map averaged over pixels at least 5 px from the frame edge). With a mask
    the map is averaged over the pixels whose whole 11x11 window lies inside
    the mask (and inside the frame), so black borders do not leak in.

    Parameters
    ----------
    a, b : (H, W) or (H, W, 3) array
        Frames of the same shape, at least 11x11 pixels.
    mask : None, "auto" or (H, W) bool array
        As in :func:`mse`.
    data_range : float
        Peak-to-peak value range (255 for 8-bit frames).

    Returns
    -------
    float
        Mean SSIM, in [-1, 1]; 1 for identical frames.

    Raises
    ------
    InputError
        Frames of different shape, smaller than 11x11, or a mask that leaves
        no complete window.
    """
    a, b = check_pair(a, b)
    if min(a.shape[:2]) < SSIM_WIN:
        raise InputError(f"frames are {size_str(a)}: SSIM needs at least "
                         f"{SSIM_WIN}x{SSIM_WIN} pixels")
    m = resolve_mask(mask, a, b)
    inner = None
    if m is not None:
        inner = cv2.erode(m.astype(np.uint8), np.ones((SSIM_WIN, SSIM_WIN), np.uint8),
                          borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
        if not inner.any():
            raise InputError(f"mask leaves no complete {SSIM_WIN}x{SSIM_WIN} window for SSIM")
    h, w = a.shape[:2]
    if h * w <= SSIM_STRIP_PIXELS:
        return _ssim_whole(luma(a), luma(b), inner, data_range)
    # large frames: the map in strips of rows, each read with the filter's reach of rows
    # above and below, so that memory is a strip's, and the result the same
    rows = max(4 * SSIM_WIN, SSIM_STRIP_PIXELS // w)
    reach = SSIM_WIN // 2 + 1
    pad = SSIM_WIN // 2
    total, count = 0.0, 0
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        p0, p1 = max(0, r0 - reach), min(h, r1 + reach)
        if p1 - p0 < SSIM_WIN:
            p0 = max(0, p1 - SSIM_WIN)
        _, smap = structural_similarity(
            luma(a[p0:p1]), luma(b[p0:p1]), data_range=data_range, gaussian_weights=True,
            sigma=SSIM_SIGMA, use_sample_covariance=False, full=True)
        part = smap[r0 - p0:r1 - p0]
        if inner is None:  # skimage's mean: the map less pad px on every side
            lo, hi = max(r0, pad), min(r1, h - pad)
            if hi > lo:
                sel = part[lo - r0:hi - r0, pad:w - pad]
                total += float(sel.sum())
                count += sel.size
        else:
            sel = inner[r0:r1]
            total += float(part[sel].sum())
            count += int(sel.sum())
    return total / count


def _ssim_whole(ya, yb, inner, data_range) -> float:
    if inner is None:
        return float(structural_similarity(
            ya, yb, data_range=data_range, gaussian_weights=True, sigma=SSIM_SIGMA,
            use_sample_covariance=False))
    _, smap = structural_similarity(
        ya, yb, data_range=data_range, gaussian_weights=True, sigma=SSIM_SIGMA,
        use_sample_covariance=False, full=True)
    return float(smap[inner].mean())


def edge_density(frame, low: float = 100, high: float = 200, mask=None) -> float:
    """Fraction of pixels that the Canny detector marks as edges.

    The frame's luma is rounded to uint8 (0-255 scale) and passed to
    ``cv2.Canny(gray, low, high)`` (3x3 Sobel aperture, L1 gradient norm,
    hysteresis thresholds ``low`` < ``high``). Sharper, less blurred frames
    have more edge pixels (the "edginess" of "Feature Matching-Based Algorithm: A Comprehensive
    Comparative Analysis for Video Stabilization").

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) array
        Pixel values on the 0-255 scale.
    low, high : float
        Canny hysteresis thresholds on the gradient magnitude.
    mask : None, "auto" or (H, W) bool array
        Pixels counted (numerator and denominator); ``"auto"`` drops the
        border fill, whose outline would otherwise count as edges.  With a
        mask, gradients whose 3x3 Sobel support leaves it are zeroed before
        Canny, so an outline cannot extend picture edges either.

    Returns
    -------
    float
        Edge pixels / counted pixels, in [0, 1].
    """
    f = as_frame(frame)
    gray = luma_u8(f)
    m = resolve_mask(mask, f)
    if m is None or m.all():
        edges = cv2.Canny(gray, float(low), float(high)) > 0
        return float(edges.mean())
    # gradients whose 3x3 support leaves the mask are set to 0: a border's strong
    # outline can neither be an edge nor promote weak picture edges through Canny's
    # hysteresis
    dx = cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    dy = cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    support = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8),
                        borderType=cv2.BORDER_CONSTANT, borderValue=0) == 0
    dx[support] = 0
    dy[support] = 0
    edges = cv2.Canny(dx, dy, float(low), float(high)) > 0
    return float(edges[m].mean())


def sharpness(frame, mask=None) -> float:
    """Variance of the Laplacian of the frame's luma (a focus / blur measure).

    ``var(L)`` where ``L = cv2.Laplacian(Y, CV_64F, ksize=1)``, i.e. the
    4-neighbour kernel ``[[0, 1, 0], [1, -4, 1], [0, 1, 0]]`` applied to the
    float64 luma ``Y`` (frame borders reflected), and the variance is taken
    over all (or the masked) pixels. Blur lowers it; noise raises it.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) array
        Pixel values on the 0-255 scale.
    mask : None, "auto" or (H, W) bool array
        Pixels over which the variance is taken.

    Returns
    -------
    float
        Variance in squared intensity units (0-255 scale), >= 0; 0 for a
        uniform or linear-ramp frame.
    """
    f = as_frame(frame)
    m = resolve_mask(mask, f)
    h, w = f.shape[:2]
    if h * w <= STRIP_PIXELS:
        lap = cv2.Laplacian(luma(f), cv2.CV_64F, ksize=1)
        return float(lap.var() if m is None else lap[m].var())
    # strips of rows, each read with one row of context (memory of a strip); the
    # variance from sums about the first strip's mean (numerically safe)
    n, s1, s2, ref = 0, 0.0, 0.0, None
    for r0 in range(0, h, STRIP_ROWS):
        r1 = min(h, r0 + STRIP_ROWS)
        p0, p1 = max(0, r0 - 1), min(h, r1 + 1)
        lap = cv2.Laplacian(luma(f[p0:p1]), cv2.CV_64F, ksize=1)[r0 - p0:r1 - p0]
        if m is not None:
            lap = lap[m[r0:r1]]
        if lap.size == 0:
            continue
        if ref is None:
            ref = float(lap.mean())
        d = lap.ravel() - ref
        n += d.size
        s1 += float(d.sum())
        s2 += float(np.square(d).sum())   # (no BLAS: its threads stall on a busy machine)
    mean = s1 / n
    return float(max(0.0, s2 / n - mean * mean))


def _pair_measures(a, b, mask, data_range, with_ssim):
    m = resolve_mask(mask, a, b)
    e = _sq_err(a, b, m)
    out = [e, _psnr_from_mse(e, data_range)]
    if with_ssim:
        out.append(ssim(a, b, mask=m, data_range=data_range))
    return out


def _result(rows, with_ssim):
    arr = np.asarray(rows, dtype=np.float64).reshape(len(rows), 3 if with_ssim else 2)
    res = {"mse": arr[:, 0], "psnr": arr[:, 1]}
    if with_ssim:
        res["ssim"] = arr[:, 2]
    return res


def interframe_series(frames: Iterable, mask=None, data_range: float = 255,
                      include_ssim: bool = True) -> dict:
    """MSE, PSNR and SSIM between every pair of consecutive frames.

    Streams: only the previous frame is held, so any iterable of frames (a
    generator reading a video) can be passed. Pair ``i`` is
    ``(frames[i], frames[i + 1])``; see :func:`mse`, :func:`psnr`, :func:`ssim`.

    Parameters
    ----------
    frames : iterable of (H, W) or (H, W, 3) arrays
        At least 2 frames, all of the same shape.
    mask : None, "auto" or (H, W) bool array
        Applied to every pair; ``"auto"`` excludes the black border of either
        frame of the pair.
    data_range : float
        Peak value for PSNR and SSIM (255 for 8-bit frames).
    include_ssim : bool
        Compute SSIM too (the slowest of the three).

    Returns
    -------
    dict of str to (N - 1,) float64 array
        ``"mse"`` (squared intensity units), ``"psnr"`` (dB, ``inf`` where a
        pair is identical) and, if ``include_ssim``, ``"ssim"`` (in [-1, 1]).

    Raises
    ------
    InputError
        Fewer than 2 frames, or frames of different sizes.
    """
    rows, prev, n = [], None, 0
    for fr in frame_stream(frames):
        n += 1
        if prev is not None:
            rows.append(_pair_measures(prev, fr, mask, float(data_range), include_ssim))
        prev = fr
    need_two(n)
    return _result(rows, include_ssim)


def itf(frames: Iterable, data_range: float = 255, cap: float | None = PSNR_CAP,
        mask=None) -> float:
    """Interframe transformation fidelity: mean PSNR of consecutive frames.

    ``ITF = 1/(N-1) * sum_{k=1}^{N-1} PSNR(frame_k, frame_{k+1})`` ("Video
    Stabilization for Aerial Video Surveillance"),
    with each PSNR first limited to ``cap`` dB so that identical consecutive
    frames (PSNR = inf) do not make the mean infinite. Higher is steadier.

    Parameters
    ----------
    frames : iterable of arrays
        At least 2 frames of the same shape (streamed).
    data_range : float
        Peak value (255 for 8-bit frames).
    cap : float or None
        Per-pair PSNR cap in dB (default :data:`PSNR_CAP` = 100). None disables
        it, and then one identical pair makes the ITF ``inf``.
    mask : None, "auto" or (H, W) bool array
        As in :func:`interframe_series`.

    Returns
    -------
    float
        Mean inter-frame PSNR in dB.
    """
    p = interframe_series(frames, mask=mask, data_range=data_range,
                          include_ssim=False)["psnr"]
    if cap is not None:
        p = np.minimum(p, float(cap))
    return float(p.mean())


def compare_series(stabilized: Iterable, original: Iterable, mask="auto",
                   data_range: float = 255, include_ssim: bool = True) -> dict:
    """MSE, PSNR and SSIM between each stabilized frame and its original.

    Frame ``i`` of the result compares ``stabilized[i]`` with ``original[i]``
    (the "stabilized vs original" curves of the dual-channel mine-rescue
    stabilizer's evaluation). Both iterables are streamed
    in lock-step.

    Parameters
    ----------
    stabilized, original : iterables of (H, W) or (H, W, 3) arrays
        The same number (>= 1) of frames, all of one shape.
    mask : None, "auto" or (H, W) bool array
        Default ``"auto"``: pixels in the black border of either frame are left
        out, so the fill introduced by stabilization is not scored as error.
        None compares every pixel.
    data_range : float
        Peak value (255 for 8-bit frames).
    include_ssim : bool
        Compute SSIM too.

    Returns
    -------
    dict of str to (N,) float64 array
        ``"mse"``, ``"psnr"`` (dB, ``inf`` for identical frames) and, if
        ``include_ssim``, ``"ssim"``.

    Raises
    ------
    InputError
        No frames, different frame counts, or frames of different sizes.
    """
    rows = []
    s_it = iter(frame_stream(stabilized, "stabilized"))
    o_it = iter(frame_stream(original, "original"))
    n = 0
    while True:
        s = next(s_it, None)
        o = next(o_it, None)
        if s is None or o is None:
            if s is not None or o is not None:
                longer = "stabilized" if s is not None else "original"
                raise InputError(f"stabilized and original differ in length: "
                                 f"{longer} has more than {n} frames")
            break
        s, o = check_pair(s, o, (f"stabilized[{n}]", f"original[{n}]"))
        rows.append(_pair_measures(s, o, mask, float(data_range), include_ssim))
        n += 1
    if n == 0:
        raise InputError("compare_series: needs at least 1 frame, got 0")
    return _result(rows, include_ssim)
