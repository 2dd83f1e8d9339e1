"""Channel protocol, the channel registry and the shared feature-channel logic."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from .._registry import Registry
from ..config import ChannelConfig
from ..keypoints import anms, nms_adaptive, nms_fixed, remove_border, spread_grid, top_k
from ..matching import match
from ..types import Correspondences, Features

__all__ = ["CHANNELS", "Channel", "FeatureChannel", "as_gray", "select_keypoints", "keypoints_to_arrays", "BORDER",
           "network_input"]

CHANNELS: Registry = Registry("channel")

#: Keypoints closer than this to the frame edge are dropped (the mine-rescue paper's
#: border keypoint removal), analysis pixels.
BORDER = 8

#: Frames smaller than this (either side) give no keypoints.
MIN_SIDE = 16


@runtime_checkable
class Channel(Protocol):
    """A source of frame-to-frame correspondences, stateful over a stream.

    ``step(gray)`` returns pairs between the previous step's frame (``src``)
    and this one (``dst``) in analysis-frame pixels; the first step after
    :meth:`reset` returns ``Correspondences.empty(n_keypoints)``.

    Optional hooks, looked up with ``getattr`` by
    :class:`~steadyframe.analysis.MotionAnalyzer`: ``last_used`` (str), the
    channel that produced the last step's pairs when a channel delegates (the
    ``auto`` channel), recorded as ``FrameReport.channel``; and
    ``feedback(report)``, called with every finished
    :class:`~steadyframe.types.FrameReport` (after the fit and any fallback), so
    a channel can learn from the quality of the fits its pairs gave.
    """

    name: str

    def reset(self) -> None: ...

    def step(self, gray: np.ndarray) -> Correspondences: ...

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences: ...


def as_gray(gray) -> np.ndarray:
    """Check an analysis frame: 2-D (or H x W x 1) uint8, returned C-contiguous."""
    g = np.asarray(gray)
    if g.ndim == 3 and g.shape[2] == 1:
        g = g[:, :, 0]
    if g.ndim != 2 or g.dtype != np.uint8:
        raise ValueError(f"analysis frame must be a 2-D uint8 array, got {g.dtype} {g.shape}")
    return np.ascontiguousarray(g)


def network_input(gray: np.ndarray, width: int) -> tuple[np.ndarray, float]:
    """A learned channel's input: ``gray`` reduced to at most ``width`` px wide
    (0 keeps it), and the scale applied (keypoints map back by ``(p + 0.5) / s - 0.5``)."""
    if not width or gray.shape[1] <= width:
        return gray, 1.0
    s = width / gray.shape[1]
    return cv2.resize(gray, (int(width), max(int(round(gray.shape[0] * s)), 8)), interpolation=cv2.INTER_AREA), s


def select_keypoints(xy: np.ndarray, scores: np.ndarray, image_size, cfg: ChannelConfig,
                     k: int | None = None, border: float | None = None, gray: np.ndarray | None = None
                     ) -> np.ndarray:
    """Indices of the keypoints to keep, in the mine-rescue paper's order: NMS (``cfg.nms``),
    border removal (radius ``border``, default ``cfg.border``), Top-K
    (``cfg.top_k``), then ``cfg.spread`` down to ``k``.

    ``image_size`` is ``(width, height)``; ``k`` defaults to ``cfg.max_keypoints``;
    ``gray`` (the analysis frame) gives adaptive NMS its local texture and
    brightness (without it, candidate density stands in for texture).
    """
    k = cfg.max_keypoints if k is None else k
    border = cfg.border if border is None else border
    idx = np.arange(len(xy), dtype=np.intp)
    nms = getattr(cfg, "nms", "none")
    if nms != "none" and idx.size:
        if nms == "fixed":
            idx = nms_fixed(xy, scores, cfg.nms_radius)
        else:
            idx = nms_adaptive(xy, scores, cfg.nms_radius, gray=gray, threshold=cfg.nms_threshold)
        idx = np.sort(idx)
    idx = idx[remove_border(xy[idx], image_size, border)]
    if idx.size == 0:
        return idx.astype(np.intp)
    if getattr(cfg, "top_k", 0) > 0:
        idx = np.sort(idx[top_k(scores[idx], cfg.top_k)])
        k = min(k, int(cfg.top_k))
    pxy, ps = xy[idx], scores[idx]
    if cfg.spread == "grid":
        sel = spread_grid(pxy, ps, image_size, cfg.grid, k)
    elif cfg.spread == "anms":
        sel = anms(pxy, ps, k)
    else:
        sel = top_k(ps, k)
    return idx[sel].astype(np.intp)


class FeatureChannel:
    """Detect-describe-match channel; subclasses implement :meth:`_detect`.

    Each frame is detected once: the previous frame's :class:`Features` are kept
    and matched against the current ones with :func:`steadyframe.matching.match`
    (``cfg.matcher``, ``cfg.ratio``, ``cfg.mutual``, ``cfg.top_n``).
    """

    name = ""
    binary = True
    descriptor_size = 32
    #: Sub-pixel refinement of matches: when > 0, each match's current-frame
    #: position is refined by a Lucas-Kanade step of this window (no pyramid),
    #: started at the matched keypoint; matches that the refinement moves by
    #: more than ``refine_max_shift`` pixels are dropped as inconsistent.
    refine_window = 0
    refine_max_shift = 1.5

    def __init__(self, cfg: ChannelConfig | None = None):
        self.cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        self._prev: Features | None = None
        self._prev_shape: tuple | None = None
        self._prev_gray: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(max_keypoints={self.cfg.max_keypoints}, spread={self.cfg.spread!r})"

    def reset(self) -> None:
        self._prev = None
        self._prev_shape = None
        self._prev_gray = None

    def _empty_features(self) -> Features:
        return Features.empty(self.descriptor_size, self.binary)

    def detect(self, gray: np.ndarray) -> Features:
        """Keypoints, scores and descriptors of one analysis frame (spread per ``cfg``)."""
        g = as_gray(gray)
        if min(g.shape) < MIN_SIDE or int(g.max()) == int(g.min()):
            return self._empty_features()
        f = self._detect(g)
        if f.descriptors is None or len(f) == 0:
            return self._empty_features()
        return f

    def _detect(self, gray: np.ndarray) -> Features:  # pragma: no cover - abstract
        raise NotImplementedError

    def _keep(self, kps, gray: np.ndarray) -> np.ndarray:
        """Indices of the OpenCV keypoints ``kps`` to keep (border, NMS, Top-K, spread per ``cfg``)."""
        xy, s = keypoints_to_arrays(kps)
        h, w = gray.shape
        return select_keypoints(xy, s, (w, h), self.cfg, gray=gray)

    def _detect_and_describe(self, extractor, gray: np.ndarray) -> Features:
        """Detect with ``extractor``, keep the selected keypoints, describe only those."""
        kps = extractor.detect(gray, None)
        if not kps:
            return self._empty_features()
        idx = self._keep(kps, gray)
        if idx.size == 0:
            return self._empty_features()
        kps, desc = extractor.compute(gray, [kps[i] for i in idx])
        if desc is None or not kps:
            return self._empty_features()
        xy, s = keypoints_to_arrays(kps)
        return Features(xy, s, desc if self.binary else np.asarray(desc, np.float32), self.binary)

    def step(self, gray: np.ndarray) -> Correspondences:
        g = as_gray(gray)
        cur = self.detect(g)
        prev, prev_shape, prev_gray = self._prev, self._prev_shape, self._prev_gray
        self._prev, self._prev_shape = cur, g.shape
        self._prev_gray = g.copy() if self.refine_window > 0 else None
        if prev is None or prev_shape != g.shape or len(prev) == 0 or len(cur) == 0:
            return Correspondences.empty(len(cur))
        c = self.cfg
        ia, ib, dist = match(prev, cur, method=c.matcher, ratio=c.ratio, mutual=c.mutual, top_n=c.top_n)
        if ia.size == 0:
            return Correspondences.empty(len(cur))
        src, dst = prev.xy[ia], cur.xy[ib]
        if prev_gray is not None:
            src, dst, dist = self._refine(prev_gray, g, src, dst, dist)
            if len(src) == 0:
                return Correspondences.empty(len(cur))
        return Correspondences(src, dst, len(cur), dist)

    def _refine(self, prev_gray, gray, src, dst, dist):
        """Sub-pixel current-frame positions of matched points (see ``refine_window``)."""
        w = int(self.refine_window)
        p0 = np.ascontiguousarray(src, np.float32).reshape(-1, 1, 2)
        p1 = np.ascontiguousarray(dst, np.float32).reshape(-1, 1, 2).copy()
        r, st, _ = cv2.calcOpticalFlowPyrLK(
            prev_gray, gray, p0, p1, winSize=(w, w), maxLevel=0,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.01),
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        if r is None:
            return src, dst, dist
        r = r.reshape(-1, 2)
        ok = st.reshape(-1) == 1
        shift = np.linalg.norm(r - dst, axis=1)
        ok &= np.isfinite(shift)
        # Not refinable (flat patch): keep the keypoint match as it is.
        out = np.where(ok[:, None], r, dst).astype(np.float32)
        keep = ~ok | (shift <= self.refine_max_shift)
        return src[keep], out[keep], dist[keep]

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        self.reset()
        self.step(gray_a)
        return self.step(gray_b)


def keypoints_to_arrays(kps) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) float32 positions and (N,) float32 responses of OpenCV keypoints."""
    if not kps:
        return np.zeros((0, 2), np.float32), np.zeros(0, np.float32)
    xy = np.array([k.pt for k in kps], np.float32).reshape(-1, 2)
    s = np.array([k.response for k in kps], np.float32)
    return xy, s
