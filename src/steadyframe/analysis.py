"""Per-frame motion analysis: analysis frame, channel, robust fit, fallbacks.

:class:`MotionAnalyzer` turns a stream of frames into one
:class:`~steadyframe.types.FrameReport` per frame, holding the motion from the
previous frame to this one (full-frame pixels).  When the channel or the fit
fails it falls back, in order, to direct alignment (ECC seeded by phase
correlation), to a motion predicted from recent frames, then to identity, and
records which in ``report.status`` and why in ``report.reason``.  Each report
names the channel that gave its motion (``report.channel``) and is handed back
to the channel's ``feedback`` hook when it has one (the ``auto`` channel learns
from it).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque

import cv2
import numpy as np

from .config import AnalysisConfig, Config
from .features import make_channel
from ._lights import light_mask
from .motion import MotionPrior, align_direct, fit_motion
from .types import FitStatus, FrameReport, MotionFit

__all__ = ["MotionAnalyzer", "prepare_gray", "analysis_scale", "mask_light_sources"]

log = logging.getLogger(__name__)


def analysis_scale(width: int, cfg: AnalysisConfig, height: int | None = None) -> float:
    """The analysis scale for ``width`` x ``height`` frames (never upscales).

    ``cfg.target_width`` applies to the longer side, so a portrait phone clip
    is analysed at the same resolution as the same clip in landscape.
    """
    if cfg.scale > 0:
        return float(cfg.scale)
    return min(1.0, cfg.target_width / float(max(width, height or 0)))


#: Low-light detection (:class:`_Preprocessor`): a clip whose analysis frames
#: have a mean luma under ``DARK_ENTER`` or a 2nd-98th percentile spread under
#: ``FLAT_ENTER`` grey levels is treated as low light; it leaves that state only
#: when the running mean rises above ``DARK_LEAVE`` and the spread above
#: ``FLAT_LEAVE`` (hysteresis: the analysis frame does not flicker between the
#: two treatments).
DARK_ENTER, DARK_LEAVE = 50.0, 65.0
FLAT_ENTER, FLAT_LEAVE = 45.0, 60.0
#: Weight of a new frame in the running light measures.
LIGHT_EMA = 0.1
#: Pixels at or above this (before equalisation) belong to a light source.
SATURATED = 235
#: Light-source blobs larger than this fraction of the frame are left alone
#: (a bright window or sky is scene, not a lamp).
MAX_LAMP_FRACTION = 0.15
#: CLAHE clip limit used in low light when CLAHE was not asked for.
LOW_LIGHT_CLAHE = 2.5
#: In low light the fit's least inlier ratio (``cfg.fit.min_inlier_ratio``)
#: is scaled by this: sensor noise adds many tracks that fit nothing, so a
#: right fit after a jolt can rest on 15-20 % of the pairs (measured on the
#: dark moving-lamp clips of ``bench lowlight``; ``min_inliers`` still applies).
LOW_LIGHT_INLIER_FACTOR = 0.6


class AnalysisPlane(np.ndarray):
    """An analysis frame (an ordinary uint8 grey array) that, in low light, also
    carries ``raw``: the same frame scaled but not denoised, masked or equalised,
    which direct alignment registers (CLAHE's fixed tiles and the smooth fill of
    masked lamps are structure that does not move with the scene)."""

    raw: np.ndarray | None = None

    def __array_finalize__(self, obj):
        self.raw = getattr(obj, "raw", None)


class _Preprocessor:
    """Grey, scaled, denoised (and optionally CLAHE-equalised) analysis frames.

    With ``cfg.low_light`` ``"auto"`` (the default when the setting is absent)
    the light level is measured on every frame (mean luma and histogram spread,
    on a subsample) and, once the clip is dark or its histogram compressed
    (:data:`DARK_ENTER`, :data:`FLAT_ENTER`, with hysteresis), the frame gets a
    stronger denoise (5x5 Gaussian), saturated light sources masked out
    (:func:`mask_light_sources`) and CLAHE.  ``"on"`` always does so, ``"off"``
    never; ``cfg.clahe`` still forces CLAHE in any light.
    """

    def __init__(self, cfg: AnalysisConfig, width: int, height: int):
        self.cfg = cfg
        self.scale = analysis_scale(width, cfg, height)
        self.size = (max(16, int(round(width * self.scale))), max(16, int(round(height * self.scale))))
        self.scale = self.size[0] / float(width)
        self._clahe = cv2.createCLAHE(clipLimit=cfg.clahe_clip, tileGridSize=(8, 8)) if cfg.clahe else None
        self._dark_clahe = cv2.createCLAHE(clipLimit=LOW_LIGHT_CLAHE, tileGridSize=(8, 8))
        self.mode = str(getattr(cfg, "low_light", "auto"))
        self._lock = threading.Lock()
        self._luma: float | None = None
        self._spread: float | None = None
        #: Whether the low-light treatment is in force (``"auto"``: as last decided).
        self.low_light = self.mode == "on"

    def _decide(self, gray: np.ndarray) -> bool:
        if self.mode != "auto":
            return self.mode == "on"
        sub = gray[::4, ::4]
        lo, hi = np.percentile(sub, (2, 98))
        m, spread = float(sub.mean()), float(hi - lo)
        with self._lock:
            if self._luma is None:
                self._luma, self._spread = m, spread
                self.low_light = m < DARK_ENTER or spread < FLAT_ENTER
            else:
                a = LIGHT_EMA
                self._luma += a * (m - self._luma)
                self._spread += a * (spread - self._spread)
                if self.low_light:
                    self.low_light = not (self._luma > DARK_LEAVE and self._spread > FLAT_LEAVE)
                else:
                    self.low_light = self._luma < DARK_ENTER or self._spread < FLAT_ENTER
            return self.low_light

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        gray = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        if self.size != (gray.shape[1], gray.shape[0]):
            gray = cv2.resize(gray, self.size, interpolation=cv2.INTER_AREA)
        dark = self._decide(gray)
        raw = gray
        d = self.cfg.denoise
        if d == "gaussian":
            gray = cv2.GaussianBlur(gray, (5, 5) if dark else (3, 3), 0)
        elif d == "median":
            gray = cv2.medianBlur(gray, 5 if dark else 3)
        elif d == "bilateral":
            gray = cv2.bilateralFilter(gray, 5, 25, 5)
        if dark:
            gray = mask_light_sources(gray)
        if self._clahe is not None:
            gray = self._clahe.apply(gray)
        elif dark:
            gray = self._dark_clahe.apply(gray)
        if dark:
            gray = gray.view(AnalysisPlane)
            gray.raw = raw
        return gray


def mask_light_sources(gray: np.ndarray, level: int = SATURATED,
                       max_fraction: float = MAX_LAMP_FRACTION) -> np.ndarray:
    """``gray`` with its near-saturated blobs (lamps, their glare) filled smoothly.

    Pixels at or above ``level`` form the blobs; each is grown by about its own
    radius (the glare around a lamp) and filled with the surrounding image
    blurred over that radius (a normalised convolution that leaves the blob
    out), so a detector finds no corner on a light source or its rim, however
    the source moves.  Returns ``gray`` itself when there is no blob, or when
    the bright area exceeds ``max_fraction`` of the frame (a sky, a window).
    """
    bright = gray >= level
    n = int(np.count_nonzero(bright))
    if n == 0 or n > max_fraction * gray.size:
        return gray
    r = int(min(31, max(3, round(2.0 * math.sqrt(n / math.pi)))))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    mask = cv2.dilate(bright.astype(np.uint8), k) > 0
    keep = (~mask).astype(np.float32)
    sigma = float(r)
    num = cv2.GaussianBlur(gray.astype(np.float32) * keep, (0, 0), sigma)
    den = cv2.GaussianBlur(keep, (0, 0), sigma)
    fill = num / np.maximum(den, 1e-3)
    far = den < 1e-3
    if far.any():
        fill[far] = float(gray[~mask].mean()) if (~mask).any() else 0.0
    out = gray.copy()
    out[mask] = np.clip(fill[mask] + 0.5, 0, 255).astype(np.uint8)
    return out


def prepare_gray(frame: np.ndarray, cfg: AnalysisConfig) -> tuple[np.ndarray, float]:
    """The analysis frame of ``frame`` and the scale it was taken at."""
    pre = _Preprocessor(cfg, frame.shape[1], frame.shape[0])
    return pre(frame), pre.scale


def _scale_matrix(s: float) -> np.ndarray:
    """Maps full-frame pixel coordinates to analysis coordinates (pixel centres kept)."""
    off = 0.5 * s - 0.5
    return np.array([[s, 0.0, off], [0.0, s, off], [0.0, 0.0, 1.0]])


class MotionAnalyzer:
    """Estimates the motion between consecutive frames of one stream.

    Parameters
    ----------
    cfg : Config
    width, height : int
        Full frame size (pixels) of the stream.

    Notes
    -----
    State (the channel's previous frame, recent motions) is reset by
    :meth:`reset`; nothing is shared between instances.
    """

    def __init__(self, cfg: Config, width: int, height: int):
        self.cfg = cfg
        self.size = (int(width), int(height))
        self._pre = _Preprocessor(cfg.analysis, width, height)
        self.scale = self._pre.scale
        self._S = _scale_matrix(self.scale)
        self._S_inv = np.linalg.inv(self._S)
        self.channel = make_channel(cfg.channel)
        self._rng = np.random.default_rng(cfg.fit.seed)
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame and the motion history."""
        self.channel.reset()
        self._prev_gray: np.ndarray | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=5)
        # what moving-object rejection remembers: the camera's recent motion and the tracked object
        self._motion_prior = MotionPrior(self._recent)
        self._rng = np.random.default_rng(self.cfg.fit.seed)

    def prepare(self, frame: np.ndarray) -> np.ndarray:
        """The analysis frame of a full-size ``frame`` (may run in another thread: its only
        state is the running light level that decides the low-light treatment)."""
        return self._pre(frame)

    def analyze(self, frame: np.ndarray | None, index: int, time_s: float | None = None, *,
                gray: np.ndarray | None = None) -> FrameReport:
        """Report for ``frame``: motion from the previous frame to this one, with diagnostics.

        ``frame`` is BGR (H, W, 3) or grey (H, W) uint8 at full size; ``gray``, when
        given, is its analysis frame from :meth:`prepare` (``frame`` is then not
        used).  Never raises on hard frames (black, blank, blurred, a cut); those
        fall back.
        """
        t0 = time.perf_counter()
        if gray is None:
            gray = self._pre(frame)
        t1 = time.perf_counter()
        corr = self.channel.step(gray)
        t2 = time.perf_counter()
        rep = FrameReport(index=index, time=time_s, n_keypoints=int(corr.n_keypoints))
        rep.channel = getattr(self.channel, "last_used", "") or self.channel.name
        if self._prev_gray is None:
            rep.status = FitStatus.FIRST
            self._prev_gray = gray
            rep.timings_ms = {"prepare": (t1 - t0) * 1e3, "features": (t2 - t1) * 1e3, "fit": 0.0}
            self._feedback(rep)
            return rep
        rep.n_matches = len(corr)
        full = corr.scaled(1.0 / self.scale)
        fit = fit_motion(full.src, full.dst, self.cfg.fit, rng=self._rng, frame_size=self.size,
                         prior=self._motion_prior)
        ratio = self.cfg.fit.min_inlier_ratio * (LOW_LIGHT_INLIER_FACTOR if self._pre.low_light else 1.0)
        # pairs on a rejected moving object are not failures of the fit: judge it on the rest
        considered = len(full) - int(getattr(fit, "moving", 0) or 0)
        weak = None
        if fit and fit.n_inliers < ratio * considered:
            weak = fit
            fit = MotionFit.failed(f"too few inliers: {fit.n_inliers} of {len(full)} "
                                   f"({100 * fit.n_inliers / len(full):.0f} % < {100 * ratio:.0f} %)", len(full))
        t3 = time.perf_counter()
        if fit:
            rep.status = FitStatus.OK
            self._accept(rep, fit)
        else:
            rep.reason = fit.reason
            self._fall_back(rep, gray, weak)
        t4 = time.perf_counter()
        rep.timings_ms = {
            "prepare": (t1 - t0) * 1e3,
            "features": (t2 - t1) * 1e3,
            "fit": (t3 - t2) * 1e3,
            "fallback": (t4 - t3) * 1e3,
        }
        self._prev_gray = gray
        self._feedback(rep)
        return rep

    def _feedback(self, rep: FrameReport) -> None:
        """Hand the finished report to a channel that learns from fits (``channel.feedback(rep)``)."""
        fb = getattr(self.channel, "feedback", None)
        if fb is not None:
            fb(rep)

    def _accept(self, rep: FrameReport, fit: MotionFit) -> None:
        rep.motion = np.asarray(fit.matrix, dtype=np.float64)
        rep.n_inliers = fit.n_inliers
        rep.rmse = float(fit.rmse)
        self._recent.append(rep.motion)

    def _fall_back(self, rep: FrameReport, gray: np.ndarray, weak: MotionFit | None = None) -> None:
        """Motion for a frame whose fit failed: direct alignment, then ``weak`` (a fit refused
        only for its small share of inliers), then the predicted motion, then identity; the
        first two only where they explain the frame clearly better than the prediction."""
        first = self.cfg.fit.fallback
        a, b = self._as_they_were(gray)  # the frames to register directly
        predicted = _predict(self._recent) if self._recent else None
        # the prediction in analysis-frame pixels, which the candidates are judged against
        pred_a = None if predicted is None else self._S @ predicted @ self._S_inv
        if first == "direct":
            # a fallback must stay cheap: a reduced copy and a short ECC
            fit = align_direct(a, b, self.cfg.fit.model, max_side=256, max_iterations=30)
            if fit:
                full = self._S_inv @ np.asarray(fit.matrix, dtype=np.float64) @ self._S
                if not _plausible(full, self.size, self.cfg.fit.max_shift):
                    rep.reason += "; direct alignment implausible"
                elif pred_a is not None and not self._explains_better(a, b, np.asarray(fit.matrix, np.float64),
                                                                      pred_a):
                    rep.reason += "; direct alignment explains the frame no better than the predicted motion"
                else:
                    rep.status = FitStatus.DIRECT
                    rep.channel = "direct"
                    rep.motion = full
                    rep.rmse = float(fit.rmse) / self.scale if np.isfinite(fit.rmse) else float("nan")
                    self._recent.append(full)
                    return
            else:
                rep.reason += f"; direct alignment failed: {fit.reason}"
        if weak is not None and first in ("direct", "predict") and pred_a is not None:
            m = self._S @ np.asarray(weak.matrix, np.float64) @ self._S_inv
            if self._explains_better(a, b, m, pred_a):
                # its inliers are few (noise added tracks that fit nothing), but they are right
                rep.status = FitStatus.OK
                rep.reason += "; kept: explains the frame better than the predicted motion"
                self._accept(rep, weak)
                return
        if first in ("direct", "predict") and predicted is not None:
            rep.status = FitStatus.PREDICTED
            rep.motion = predicted
            return
        rep.status = FitStatus.IDENTITY
        rep.motion = np.eye(3)

    def _as_they_were(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The previous and this analysis frame to register directly: in low light as they
        were, before denoising, lamp fill and CLAHE (:class:`AnalysisPlane`), else as analysed."""
        a, b = getattr(self._prev_gray, "raw", None), getattr(gray, "raw", None)
        return (self._prev_gray, gray) if a is None or b is None else (a, b)

    @staticmethod
    def _explains_better(prev: np.ndarray, gray: np.ndarray, motion: np.ndarray, predicted: np.ndarray) -> bool:
        """Whether ``motion`` (analysis-frame pixels) brings ``gray`` onto ``prev`` clearly
        better than ``predicted`` does: by :data:`DIRECT_MARGIN` of the prediction's error.

        On a frame with little texture every motion matches about as well, and
        the one the camera was already making is the safer guess.
        """
        e_direct = photometric_error(prev, gray, motion)
        e_pred = photometric_error(prev, gray, predicted)
        return e_direct <= (1.0 - DIRECT_MARGIN) * e_pred


#: A direct alignment replaces the predicted motion only when it leaves at least this much less
#: :func:`photometric_error` (a fraction of the prediction's).
DIRECT_MARGIN = 0.1


def photometric_error(prev: np.ndarray, cur: np.ndarray, motion: np.ndarray, *, min_overlap: float = 0.5) -> float:
    """How badly ``motion`` brings ``cur`` back onto ``prev``: one minus their correlation, 0 (same) to 2.

    ``motion`` maps ``prev``'s pixels to ``cur``'s.  Both images are lightly
    blurred (sensor noise is not structure) and compared zero-mean and
    normalised, as ECC compares them, so a change of exposure or of a lamp's
    brightness does not count; only pixels that ``motion`` keeps inside
    ``cur`` count, and a motion that keeps less than ``min_overlap`` of the
    frame scores infinity.

    >>> import numpy as np
    >>> a = (np.indices((60, 80)).sum(0) % 16 * 16).astype(np.uint8)
    >>> b = np.roll(a, 3, axis=1)                       # the scene moves 3 px right
    >>> shift = np.array([[1, 0, 3], [0, 1, 0], [0, 0, 1]], float)
    >>> photometric_error(a, b, shift) < 0.05 < photometric_error(a, b, np.eye(3))
    True
    """
    h, w = prev.shape[:2]
    M = np.asarray(motion, dtype=np.float64)
    if not np.all(np.isfinite(M)):
        return float("inf")
    a = cv2.GaussianBlur(prev.astype(np.float32), (0, 0), 1.0)
    b = cv2.GaussianBlur(cur.astype(np.float32), (0, 0), 1.0)
    inv = cv2.WARP_INVERSE_MAP
    back = cv2.warpPerspective(b, M, (w, h), flags=cv2.INTER_LINEAR | inv, borderMode=cv2.BORDER_CONSTANT)
    valid = cv2.warpPerspective(np.ones((h, w), np.uint8), M, (w, h), flags=cv2.INTER_NEAREST | inv,
                                borderMode=cv2.BORDER_CONSTANT) > 0
    if int(valid.sum()) < min_overlap * h * w:
        return float("inf")
    # lamps and their glow move on their own: they are not the scene
    for img, warp in ((prev, False), (cur, True)):
        if img.dtype == np.uint8:
            lights = light_mask(img)
            if lights is not None:
                if warp:
                    lights = cv2.warpPerspective(lights.astype(np.uint8), M, (w, h), flags=cv2.INTER_NEAREST | inv,
                                                 borderMode=cv2.BORDER_CONSTANT) > 0
                valid &= ~lights
    if int(valid.sum()) < 0.25 * min_overlap * h * w:
        return float("inf")
    x, y = a[valid] - a[valid].mean(), back[valid] - back[valid].mean()
    norm = float(np.sqrt(np.dot(x, x) * np.dot(y, y)))
    return 1.0 - float(np.dot(x, y)) / norm if norm > 0 else float("inf")


def _plausible(m: np.ndarray, size: tuple[int, int], max_shift: float) -> bool:
    if not np.all(np.isfinite(m)):
        return False
    w, h = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = m @ c
    if abs(p[2]) < 1e-9:
        return False
    shift = np.hypot(*(p[:2] / p[2] - c[:2]))
    det = np.linalg.det(m[:2, :2])
    # no camera zooms by more than 10 % between two frames (2.6 %, 30 fps, is a fast optical zoom)
    return shift <= max_shift * np.hypot(w, h) and 0.81 < det < 1.21


def _predict(recent) -> np.ndarray:
    """Element-wise median of recent motions: the camera keeps doing what it did."""
    m = np.median(np.stack(list(recent)), axis=0)
    return m / m[2, 2]
