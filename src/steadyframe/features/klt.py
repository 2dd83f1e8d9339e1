"""``klt``: Shi-Tomasi corners tracked by pyramidal Lucas-Kanade.

* Corners: ``cv2.goodFeaturesToTrack`` (quality ``cfg.quality``, minimum
  distance ``cfg.min_distance``), several times more than needed, then spread
  over the frame per ``cfg.spread`` (scored by their minimum eigenvalue).
* Tracking: pyramidal LK (window ``cfg.klt_window``, ``cfg.klt_levels``
  levels) from the previous frame to the current one, then a forward-backward
  check: each tracked point is tracked back and dropped when it lands more
  than ``cfg.klt_fb_threshold`` pixels from where it started.  The backward
  pass starts from the original point (``OPTFLOW_USE_INITIAL_FLOW``), so it
  needs no pyramid and costs about a quarter of the forward one; a wrong
  forward track still comes back displaced (or fails to converge) and is
  dropped.
* Re-detection: when fewer than ``cfg.klt_min_tracks`` tracks survive, new
  corners are added away from the surviving ones (at least
  ``cfg.min_distance``), up to ``cfg.max_keypoints`` in all.

``distance`` of the correspondences is the forward-backward error.

The tracker underneath is public, for callers that bring their own points
(the ``superpoint`` channel's hybrid mode tracks its keyframe's keypoints):
:meth:`KltChannel.seed` starts from a frame and points, :meth:`KltChannel.track`
follows them into the next frame (no re-detection), :meth:`KltChannel.ready`
says whether it can, and :attr:`KltChannel.points` holds the survivors.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..config import ChannelConfig
from ..keypoints import remove_border
from ..types import Correspondences
from ._base import BORDER, CHANNELS, MIN_SIDE, as_gray, select_keypoints

__all__ = ["KltChannel"]

#: Corner candidates detected per corner wanted (then spread).
OVERSAMPLE = 3
_NO_POINTS = np.zeros((0, 2), np.float32)


@CHANNELS.register("klt")
class KltChannel:
    name = "klt"

    def __init__(self, cfg: ChannelConfig | None = None):
        self.cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        c = self.cfg
        self._win = (int(c.klt_window), int(c.klt_window))
        self._crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
        self._back_crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 0.01)
        r = max(int(c.min_distance), 1)
        self._disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        self.reset()

    def __repr__(self) -> str:
        c = self.cfg
        return (f"KltChannel(max_keypoints={c.max_keypoints}, window={c.klt_window}, "
                f"levels={c.klt_levels}, fb={c.klt_fb_threshold})")

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._pts = _NO_POINTS

    # -- corners -------------------------------------------------------------
    def _detect(self, gray: np.ndarray, existing: np.ndarray, want: int) -> np.ndarray:
        """Up to ``want`` new corners at least ``min_distance`` from ``existing``."""
        h, w = gray.shape
        if want <= 0 or min(h, w) < MIN_SIDE or int(gray.max()) == int(gray.min()):
            return _NO_POINTS
        c = self.cfg
        mask = np.zeros((h, w), np.uint8)
        b = BORDER
        mask[b:h - b, b:w - b] = 255
        if len(existing):
            taken = np.zeros((h, w), np.uint8)
            ij = np.rint(existing).astype(np.intp)
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
            taken[ij[ok, 1], ij[ok, 0]] = 255
            mask[cv2.dilate(taken, self._disk) > 0] = 0
        n_cand = int(min(OVERSAMPLE * want, 100_000))
        pts = cv2.goodFeaturesToTrack(gray, n_cand, float(c.quality), float(c.min_distance),
                                      mask=mask, blockSize=3)
        if pts is None or len(pts) == 0:
            return _NO_POINTS
        xy = pts.reshape(-1, 2).astype(np.float32)
        if len(xy) <= want and c.spread != "anms":
            return xy
        # goodFeaturesToTrack returns corners strongest first; score them by
        # rank (grid/none) or by their minimum eigenvalue (anms needs ratios).
        if c.spread == "anms":
            eig = cv2.cornerMinEigenVal(gray, 3)
            ij = np.rint(xy).astype(np.intp)
            scores = eig[ij[:, 1], ij[:, 0]].astype(np.float32)
        else:
            scores = np.arange(len(xy), 0, -1, dtype=np.float32)
        idx = select_keypoints(xy, scores, (w, h), c, k=want, border=0)
        return xy[idx]

    # -- tracker -------------------------------------------------------------
    @property
    def points(self) -> np.ndarray:
        """The points being tracked, (N, 2) float32 in the last frame seen (a copy)."""
        return self._pts.copy()

    def ready(self, gray: np.ndarray) -> bool:
        """Whether :meth:`track` can run on ``gray``: the tracker holds a previous
        frame of the same size, and the frame is not too small to track in."""
        g = as_gray(gray)
        return self._prev is not None and self._prev.shape == g.shape and min(g.shape) >= MIN_SIDE

    def seed(self, gray: np.ndarray, points: np.ndarray) -> None:
        """Start tracking ``points`` ((N, 2) pixel positions in ``gray``) from
        ``gray``; the earlier frame and tracks are forgotten."""
        self._prev = as_gray(gray).copy()
        self._pts = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 2))

    def track(self, gray: np.ndarray) -> Correspondences:
        """Track the current points from the previous frame into ``gray``, with
        the forward-backward check, and never add new corners.

        The survivors become the current points and ``gray`` the previous frame.
        Returns their correspondences (previous -> ``gray``; ``distance`` the
        forward-backward error, ``n_keypoints`` the survivors).  Needs
        :meth:`ready`; otherwise raises ``ValueError``.

        >>> import cv2, numpy as np
        >>> a = np.zeros((120, 160), np.uint8)
        >>> a = cv2.GaussianBlur(cv2.rectangle(a, (40, 30), (100, 80), 255, -1), (0, 0), 2)
        >>> klt = KltChannel()
        >>> klt.seed(a, [[40, 30], [100, 80]])          # two corners of the rectangle
        >>> c = klt.track(np.roll(a, 2, axis=1))        # the scene moves 2 px to the right
        >>> bool(np.abs(c.dst - c.src - [2, 0]).max() < 0.05)
        True
        """
        g = as_gray(gray)
        if not self.ready(g):
            raise ValueError("KLT tracker has no previous frame of this size: seed() it first")
        c = self.cfg
        prev, pts = self._prev, self._pts
        src = dst = _NO_POINTS
        fb = np.zeros(0, np.float32)
        if len(pts):
            p0 = pts.reshape(-1, 1, 2)
            p1, st, _ = cv2.calcOpticalFlowPyrLK(prev, g, p0, None, winSize=self._win,
                                                 maxLevel=int(c.klt_levels), criteria=self._crit)
            if p1 is not None:
                pb, st_b, _ = cv2.calcOpticalFlowPyrLK(g, prev, p1, p0.copy(), winSize=self._win,
                                                       maxLevel=0, criteria=self._back_crit,
                                                       flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
                p1 = p1.reshape(-1, 2)
                err = np.linalg.norm(pb.reshape(-1, 2) - pts, axis=1)
                h, w = g.shape
                good = ((st.reshape(-1) == 1) & (st_b.reshape(-1) == 1)
                        & np.isfinite(err) & (err <= c.klt_fb_threshold)
                        & remove_border(p1, (w, h), 0))
                src, dst, fb = pts[good], p1[good], err[good].astype(np.float32)
        self._prev = g.copy()
        self._pts = np.ascontiguousarray(dst, np.float32)
        if len(src) == 0:
            return Correspondences.empty(0)
        return Correspondences(src, dst, len(dst), fb)

    # -- stream --------------------------------------------------------------
    def step(self, gray: np.ndarray) -> Correspondences:
        g = as_gray(gray)
        c = self.cfg
        if not self.ready(g):
            self.seed(g, self._detect(g, _NO_POINTS, c.max_keypoints))
            return Correspondences.empty(len(self._pts))
        corr = self.track(g)
        if len(self._pts) < c.klt_min_tracks:
            new = self._detect(g, self._pts, c.max_keypoints - len(self._pts))
            if len(new):
                self._pts = np.ascontiguousarray(np.concatenate([self._pts, new]), np.float32)
        if len(corr) == 0:
            return Correspondences.empty(len(self._pts))
        return Correspondences(corr.src, corr.dst, len(self._pts), corr.distance)

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        self.reset()
        self.step(gray_a)
        return self.step(gray_b)
