"""Residual jitter: how much high-frequency shake is left in a stabilised clip.

The measure is peer-neutral: it looks only at the stabilised frames and the
ideal (shake-free) frames of a synthetic clip, never at any stabiliser's
internals.  Each stabilised frame is registered to its ideal frame (ORB +
RANSAC similarity to initialise, then ECC refinement with a homography by
default, over the pixels valid in both frames so black borders are ignored),
giving a *misalignment* ``A[i]`` that maps ideal-frame points to the
stabilised frame.  Its displacement is measured on a 3x3 grid of points at
the quarter positions of the frame (``x in {W/4, W/2, 3W/4}``, same for y) in
full-resolution pixels.

Only the high-frequency part counts: for every grid point the displacement
signal minus its Gaussian-smoothed version (``sigma = cutoff_frames / 2``,
``nearest`` ends by default; ``ends="linear"`` extends the signal
point-symmetrically so a steady drift at the clip's ends is not counted), so a constant or slowly varying crop, zoom or offset is not
jitter.  ``rms_px`` is the RMS of that residual over grid points and frames.
(A rotation or zoom wobble moves grid points in opposite directions; using
every grid point, rather than only their mean vector, keeps it visible.)
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..types import InputError, OptionError

__all__ = [
    "JitterResult",
    "residual_jitter",
    "residual_jitter_files",
    "path_jitter",
    "register_to_ideal",
    "grid_points",
]

_MODELS = ("homography", "affine", "similarity")


@dataclass(frozen=True, eq=False)
class JitterResult:
    """Residual jitter of a stabilised clip against its ideal clip.

    Attributes
    ----------
    rms_px : float
        RMS high-frequency misalignment, full-resolution pixels (NaN when no
        frame could be registered).
    per_frame : (N,) float
        Per-frame high-frequency magnitude (RMS over the grid points); NaN on
        failed frames.
    displacement : (N, 2) float
        Raw per-frame misalignment: mean displacement vector of the grid
        points (x, y), px; NaN on failed frames.
    failed : (N,) bool
        Frames that could not be registered (excluded from ``rms_px``; their
        displacement is interpolated from neighbours before smoothing).
    matrices : (N, 3, 3) float
        Misalignment per frame, ideal frame -> stabilised frame (NaN if failed).
    info : dict
        Settings and bookkeeping (frame counts compared, size, model ...).
    """

    rms_px: float
    per_frame: np.ndarray
    displacement: np.ndarray
    failed: np.ndarray
    matrices: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.per_frame.shape[0])

    @property
    def n_failed(self) -> int:
        return int(np.count_nonzero(self.failed))

    def to_dict(self, *, per_frame: bool = True) -> dict:
        """JSON-serialisable summary (NaN written as None)."""

        def clean(a):
            a = np.asarray(a, np.float64)
            return [None if not math.isfinite(v) else round(float(v), 6) for v in a.ravel()] \
                if a.ndim == 1 else [clean(r) for r in a]

        d = {
            "rms_px": None if not math.isfinite(self.rms_px) else float(self.rms_px),
            "n_frames": self.n_frames,
            "n_failed": self.n_failed,
            **self.info,
        }
        if per_frame:
            d["per_frame"] = clean(self.per_frame)
            d["displacement"] = clean(self.displacement)
            d["failed"] = [bool(v) for v in self.failed]
        return d


# --------------------------------------------------------------------------- measure


def grid_points(size: tuple[int, int]) -> np.ndarray:
    """(9, 2) x-y points at the quarter positions of a ``(w, h)`` frame."""
    w, h = size
    xs = np.array([0.25, 0.5, 0.75]) * w - 0.5
    ys = np.array([0.25, 0.5, 0.75]) * h - 0.5
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def _grid_displacement(mats: np.ndarray, size) -> np.ndarray:
    """(N, K, 2) displacement of the grid points under (N, 3, 3) matrices."""
    g = grid_points(size)
    p = np.concatenate([g, np.ones((len(g), 1))], axis=1)
    q = np.einsum("nij,kj->nki", mats, p)
    return q[..., :2] / q[..., 2:3] - g[None]


def _check_cutoff(cutoff_frames) -> float:
    c = float(cutoff_frames)
    if not (math.isfinite(c) and c > 0):
        raise OptionError(f"cutoff_frames must be a positive number, got {cutoff_frames!r}")
    return c


def _smooth(d: np.ndarray, sigma: float, ends: str) -> np.ndarray:
    if ends == "nearest":
        return gaussian_filter1d(d, sigma=sigma, axis=0, mode="nearest")
    # "linear": point-symmetric extension (2*d[0] - d[k]) keeps linear trends at the ends
    pad = min(len(d) - 1, int(math.ceil(4 * sigma)))
    if pad < 1:
        return gaussian_filter1d(d, sigma=sigma, axis=0, mode="nearest")
    head = 2 * d[:1] - d[pad:0:-1]
    tail = 2 * d[-1:] - d[-2:-pad - 2:-1]
    ext = np.concatenate([head, d, tail], axis=0)
    return gaussian_filter1d(ext, sigma=sigma, axis=0, mode="nearest")[pad:pad + len(d)]


def _check_ends(ends: str) -> str:
    if ends not in ("nearest", "linear"):
        raise OptionError(f"unknown ends {ends!r}; choose nearest or linear")
    return ends


def _high_frequency(disp: np.ndarray, failed: np.ndarray, cutoff: float, ends: str = "nearest"):
    """Per-frame HF magnitude (N,) and the overall RMS from (N, K, 2) displacements."""
    n = disp.shape[0]
    per = np.full(n, np.nan)
    ok = ~failed
    if not ok.any():
        return per, float("nan")
    d = disp.reshape(n, -1).copy()
    if failed.any():
        idx = np.arange(n)
        for j in range(d.shape[1]):
            d[failed, j] = np.interp(idx[failed], idx[ok], d[ok, j])
    smooth = _smooth(d, cutoff / 2.0, ends)
    hf = (d - smooth).reshape(disp.shape)
    mag2 = np.mean(np.sum(hf * hf, axis=2), axis=1)
    per[ok] = np.sqrt(mag2[ok])
    return per, float(np.sqrt(np.mean(mag2[ok])))


def path_jitter(matrices, size: tuple[int, int], cutoff_frames: float = 15, *,
                ends: str = "nearest") -> float:
    """High-frequency RMS misalignment (px) from known per-frame matrices.

    ``matrices[i]`` (N, 3, 3) maps ideal frame ``i`` to the frame being judged
    (e.g. a synthetic clip's ``jitter`` for the unstabilised shaky clip); the
    result is what :func:`residual_jitter` measures from images.
    """
    cutoff = _check_cutoff(cutoff_frames)
    ends = _check_ends(ends)
    M = np.asarray(matrices, np.float64).reshape(-1, 3, 3)
    if len(M) == 0:
        return float("nan")
    disp = _grid_displacement(M, size)
    failed = ~np.all(np.isfinite(disp.reshape(len(M), -1)), axis=1)
    return _high_frequency(disp, failed, cutoff, ends)[1]


# --------------------------------------------------------------------------- registration


def _grey(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 2:
        return img if img.dtype == np.uint8 else np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 3 and img.shape[2] == 1:
        return _grey(img[:, :, 0])
    if img.ndim == 3 and img.shape[2] in (3, 4):
        if img.dtype != np.uint8:
            img = np.clip(img, 0, 255).astype(np.uint8)
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    raise InputError(f"frames must be (h, w) or (h, w, 3) arrays, got shape {img.shape}")


def _valid_mask(img: np.ndarray) -> np.ndarray:
    """255 except on black borders (e.g. left by a stabiliser's warp).

    A border is near-black (max channel <= 4) and connected to the frame edge;
    it is widened by 3 px to drop the pixels blended with black by the warp.
    Dark areas of the picture itself are kept unless they touch the edge:
    masking them needlessly biases OpenCV's masked ECC.
    """
    if img.ndim == 3:
        top = img[:, :, :3].max(axis=2)
    else:
        top = img
    dark = (top <= 4).astype(np.uint8)
    h, w = dark.shape
    if not (dark[0].any() or dark[-1].any() or dark[:, 0].any() or dark[:, -1].any()):
        return np.full((h, w), 255, np.uint8)
    n, labels = cv2.connectedComponents(dark, connectivity=4)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    edge = edge[edge > 0]
    border = np.isin(labels, edge).astype(np.uint8)
    border = cv2.dilate(border, np.ones((7, 7), np.uint8))
    return np.where(border > 0, 0, 255).astype(np.uint8)


_ORB = None


def _orb():
    global _ORB
    if _ORB is None:
        _ORB = cv2.ORB_create(nfeatures=1500, fastThreshold=10)
    return _ORB


def _feature_init(tmpl, inp, tmask, imask):
    orb = _orb()
    k1, d1 = orb.detectAndCompute(tmpl, tmask)
    k2, d2 = orb.detectAndCompute(inp, imask)
    if d1 is None or d2 is None or len(k1) < 8 or len(k2) < 8:
        return None
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    if len(matches) < 8:
        return None
    src = np.float32([k1[m.queryIdx].pt for m in matches])
    dst = np.float32([k2[m.trainIdx].pt for m in matches])
    A, inl = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=2.0,
                                         maxIters=2000, confidence=0.995)
    if A is None or inl is None or int(inl.sum()) < 8:
        return None
    return np.vstack([A, [0.0, 0.0, 1.0]])


def _phase_init(tmpl, inp):
    a = np.float32(tmpl)
    b = np.float32(inp)
    win = cv2.createHanningWindow(a.shape[::-1], cv2.CV_32F)
    (dx, dy), resp = cv2.phaseCorrelate(a, b, win)
    return _T(dx, dy), resp


def _T(tx, ty):
    return np.array([[1.0, 0.0, tx], [0.0, 1.0, ty], [0.0, 0.0, 1.0]])


_ECC_TYPES = {"homography": cv2.MOTION_HOMOGRAPHY, "affine": cv2.MOTION_AFFINE,
              "similarity": cv2.MOTION_EUCLIDEAN}


def _ecc(tmpl, inp, tmask, imask, init, model, iters, eps):
    motion = _ECC_TYPES[model]
    if model == "similarity":
        # ECC has no similarity model; refine with affine (a zoom must be allowed)
        motion = cv2.MOTION_AFFINE
    warp = (init if motion == cv2.MOTION_HOMOGRAPHY else init[:2]).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iters, eps)
    a, b = np.float32(tmpl), np.float32(inp)
    if hasattr(cv2, "findTransformECCWithMask"):
        cc, warp = cv2.findTransformECCWithMask(a, b, tmask, imask, warp, motion, crit, 3)
    else:  # OpenCV 4.x: only the input mask
        cc, warp = cv2.findTransformECC(a, b, warp, motion, crit, imask, 3)
    M = np.eye(3)
    M[: warp.shape[0]] = warp
    return M, float(cc)


def register_to_ideal(stabilized: np.ndarray, ideal: np.ndarray, *, max_side: int = 480,
                      model: str = "homography", min_cc: float = 0.5, init: np.ndarray | None = None):
    """Misalignment of one stabilised frame against its ideal frame.

    Returns ``(A, cc)``: ``A`` (3x3, full-resolution ideal pixels -> stabilised
    pixels) or None when registration fails, and the final ECC correlation
    coefficient.  Frames must have the same size.

    ECC starts from phase correlation (a shift) and, when given, from ``init``
    (e.g. the previous frame's answer: a zoomed or rotated output stays close
    to it), and keeps the better-correlated result; ORB + RANSAC starts it when
    neither converges.  A shift alone can lead ECC to a wrong local optimum on
    a zoomed output.
    """
    if model not in _MODELS:
        raise OptionError(f"unknown model {model!r}; choose one of {', '.join(_MODELS)}")
    h, w = ideal.shape[:2]
    if stabilized.shape[:2] != (h, w):
        raise InputError(f"frame sizes differ: {stabilized.shape[1]}x{stabilized.shape[0]} vs {w}x{h}")
    s = min(1.0, float(max_side) / max(w, h))
    gi, gs = _grey(ideal), _grey(stabilized)
    mi, ms = _valid_mask(ideal), _valid_mask(stabilized)
    if s < 1.0:
        size = (max(8, int(round(w * s))), max(8, int(round(h * s))))
        sx, sy = size[0] / w, size[1] / h
        gi = cv2.resize(gi, size, interpolation=cv2.INTER_AREA)
        gs = cv2.resize(gs, size, interpolation=cv2.INTER_AREA)
        mi = cv2.resize(mi, size, interpolation=cv2.INTER_NEAREST)
        ms = cv2.resize(ms, size, interpolation=cv2.INTER_NEAREST)
    else:
        sx = sy = 1.0
    if cv2.countNonZero(mi) < 64 or cv2.countNonZero(ms) < 64:
        return None, float("nan")
    S = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])

    def refined(start):
        try:
            R, c = _ecc(gi, gs, mi, ms, start, model, 100, 1e-6)
        except cv2.error:
            return None, float("nan")
        return (R, c) if np.all(np.isfinite(R)) else (None, c)

    # ECC from the given start and from phase correlation, the better kept; ORB + RANSAC if neither holds
    A, cc = None, float("nan")
    starts = []
    if init is not None and np.all(np.isfinite(init)):
        starts.append(S @ np.asarray(init, np.float64) @ np.linalg.inv(S))
    shift, resp = _phase_init(gi, gs)
    if resp >= 0.02:
        starts.append(shift)
    for start in starts:
        R, c = refined(start)
        if R is not None and c >= min_cc and (A is None or c > cc):
            A, cc = R, c
        elif A is None:
            cc = c  # the failed attempt's correlation, reported if nothing holds
    if A is None:
        start = _feature_init(gi, gs, mi, ms)
        if start is not None:
            R, c = refined(start)
            A, cc = (R, c) if R is not None and c >= min_cc else (None, c)
    if A is None:
        return None, cc
    A = np.linalg.inv(S) @ A @ S
    A /= A[2, 2]
    # a misalignment that throws the frame centre out of the frame is not a registration
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    q = A @ c
    if abs(q[2]) < 1e-9 or np.hypot(*(q[:2] / q[2] - c[:2])) > 0.5 * max(w, h):
        return None, cc
    return A, cc


def _match_size(stab: np.ndarray, ideal_shape) -> np.ndarray:
    h, w = ideal_shape[:2]
    sh, sw = stab.shape[:2]
    if (sh, sw) == (h, w):
        return stab
    if abs(sw / sh - w / h) > 0.01 * (w / h):
        raise InputError(
            f"stabilised frames are {sw}x{sh} but ideal frames are {w}x{h}: aspect ratios differ"
        )
    interp = cv2.INTER_AREA if sw > w else cv2.INTER_LINEAR
    return cv2.resize(stab, (w, h), interpolation=interp)


def residual_jitter(stabilized_frames: Iterable[np.ndarray], ideal_frames: Iterable[np.ndarray], *,
                    cutoff_frames: float = 15, max_side: int = 480, model: str = "homography",
                    min_cc: float = 0.5, ends: str = "nearest") -> JitterResult:
    """Residual high-frequency jitter of stabilised frames against ideal frames.

    Both arguments are iterables of (h, w, 3) uint8 BGR (or grey) frames and are
    consumed one pair at a time (memory stays bounded).  Stabilised frames of a
    different size are resized to the ideal size when the aspect ratio matches
    (else InputError).  When one sequence is longer, the first ``min`` frames
    are compared; ``info`` records both counts as far as they were read.

    ``ends`` chooses how the smoothing treats the clip's ends: ``"nearest"``
    (repeat the end value) or ``"linear"`` (point-symmetric extension, which
    does not mistake a steady drift near the ends for jitter).
    """
    cutoff = _check_cutoff(cutoff_frames)
    ends = _check_ends(ends)
    if model not in _MODELS:
        raise OptionError(f"unknown model {model!r}; choose one of {', '.join(_MODELS)}")
    if int(max_side) < 32:
        raise OptionError(f"max_side must be at least 32, got {max_side!r}")
    it_s, it_i = iter(stabilized_frames), iter(ideal_frames)
    mats, ccs = [], []
    last_good = None  # the latest registration found: where ECC starts for the next frame
    size = None
    stab_size = None
    longer = None
    while True:
        s = next(it_s, None)
        g = next(it_i, None)
        if s is None or g is None:
            if s is not None:
                longer = "stabilized"
            elif g is not None:
                longer = "ideal"
            break
        s, g = np.asarray(s), np.asarray(g)
        if size is None:
            size = (int(g.shape[1]), int(g.shape[0]))
            stab_size = (int(s.shape[1]), int(s.shape[0]))
        elif (g.shape[1], g.shape[0]) != size:
            raise InputError(f"ideal frame {len(mats)} is {g.shape[1]}x{g.shape[0]}, not {size[0]}x{size[1]}")
        s = _match_size(s, g.shape)
        A, cc = register_to_ideal(s, g, max_side=max_side, model=model, min_cc=min_cc, init=last_good)
        last_good = A if A is not None else last_good
        mats.append(A if A is not None else np.full((3, 3), np.nan))
        ccs.append(cc)
    n = len(mats)
    if n == 0:
        raise InputError("no frames to compare")
    M = np.asarray(mats)
    failed = ~np.all(np.isfinite(M.reshape(n, -1)), axis=1)
    disp = _grid_displacement(np.where(failed[:, None, None], np.eye(3), M), size)
    per, rms = _high_frequency(disp, failed, cutoff, ends)
    mean_disp = disp.mean(axis=1)
    mean_disp[failed] = np.nan
    cc = np.asarray(ccs, float)
    info = {
        "n_compared": n,
        "longer": longer,
        "size": list(size),
        "stabilized_size": list(stab_size),
        "cutoff_frames": cutoff,
        "ends": ends,
        "max_side": int(max_side),
        "model": model,
        "mean_cc": float(np.nanmean(cc)) if np.isfinite(cc).any() else float("nan"),
    }
    return JitterResult(rms, per, mean_disp, failed, M, info)


# --------------------------------------------------------------------------- files


def _read_video(path: str) -> Iterator[np.ndarray]:
    import av

    try:
        container = av.open(path)
    except (av.error.FileNotFoundError, FileNotFoundError):
        raise InputError(f"video not found: {path}") from None
    except av.error.FFmpegError as e:
        raise InputError(f"cannot open video {path}: {e}") from None
    with container:
        if not container.streams.video:
            raise InputError(f"no video stream in {path}")
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        try:
            for frame in container.decode(stream):
                yield frame.to_ndarray(format="bgr24")
        except av.error.FFmpegError as e:
            raise InputError(f"cannot decode {path}: {e}") from None


def residual_jitter_files(stabilized_path: str | os.PathLike, ideal_path: str | os.PathLike,
                          **kw) -> JitterResult:
    """:func:`residual_jitter` of two video files (read with PyAV, streamed).

    ``info`` gains ``n_stabilized`` / ``n_ideal`` (frames in each file) and the
    paths; the first ``min`` frames are compared.
    """
    sp, ip = os.fspath(stabilized_path), os.fspath(ideal_path)
    for p in (sp, ip):
        if not os.path.isfile(p):
            raise InputError(f"video not found: {p}")
    gen_s, gen_i = _read_video(sp), _read_video(ip)
    counts = {"s": 0, "i": 0}

    def counted(gen, key):
        for f in gen:
            counts[key] += 1
            yield f

    cs, ci = counted(gen_s, "s"), counted(gen_i, "i")
    res = residual_jitter(cs, ci, **kw)
    # count what is left of the longer file (decoded, not compared)
    for _ in cs:
        pass
    for _ in ci:
        pass
    res.info.update({"stabilized_path": sp, "ideal_path": ip,
                     "n_stabilized": counts["s"], "n_ideal": counts["i"]})
    return res
