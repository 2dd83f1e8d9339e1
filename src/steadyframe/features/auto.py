"""``auto``: picks the channel for each frame from the scene and from recent fits.

The mine-rescue stabilizer selects "the most appropriate channel according to
the operating environment"; this channel does so per frame:

* **Scene measures** (:func:`measure_scene`, on a reduced copy of the analysis
  frame, about a millisecond): texture (density of corners whose minimum
  eigenvalue clears an absolute floor, so sensor noise on a dark frame does not
  count as texture), light (mean luma), contrast (1st-99th percentile spread)
  and sharpness (variance of the Laplacian).
* **A ladder** (:func:`ladder`): KLT first (fast, sub-pixel, and it tracks
  what few corners a poor scene has), then direct alignment, then the
  rotation- and scale-invariant descriptors (SIFT, ORB, AKAZE, SuperPoint when
  its runtime is installed).  The scene sets how far direct alignment is
  trusted (:func:`direct_trust`): an ECC correlation of 0.75 in textureless,
  dark or blurred scenes (where keypoints are scarce or smeared and ECC copes),
  0.9 in sharp textured ones, where descriptors are the better judges.
* **A check of every answer**: the chosen channel's correspondences must hold
  a consensus (:func:`consensus`: a similarity fitted by RANSAC keeps at least
  :data:`MIN_CONSENSUS` pairs and :data:`MIN_CONSENSUS_RATIO` of them; for
  direct alignment, the ECC correlation).  When they do not, the next rung is
  tried on the same pair of frames.
* **Fit feedback**: :class:`~steadyframe.analysis.MotionAnalyzer` calls
  :meth:`AutoChannel.feedback` with each frame's report; a failed fit counts
  against the channel that produced it.
* **Hysteresis**: the preferred channel is retried on every frame until it
  has failed :data:`FAILS_TO_HOLD` frames in a row; then the channel that
  replaced it is kept for :data:`HOLD_FRAMES` frames (unless its own fits
  fail); a change of scene class takes effect only after it has lasted
  :data:`SCENE_FRAMES` frames.  A one-frame failure (a jolt, a flash) costs
  one frame on another channel, and a scene where the preferred channel keeps
  failing does not pay for it on every frame.

:attr:`AutoChannel.last_used` names the channel whose correspondences the last
:meth:`~AutoChannel.step` returned (recorded in every frame's report).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..config import ChannelConfig
from ..types import Correspondences, FitStatus, OptionError
from ._base import CHANNELS, as_gray

__all__ = ["AutoChannel", "SceneMeasure", "measure_scene", "ladder", "direct_trust", "consensus", "FEATURE_CHANNELS"]

log = logging.getLogger(__name__)

#: Feature channels auto may use, in order of preference for textured scenes.
FEATURE_CHANNELS = ("klt", "sift", "orb", "akaze", "superpoint")
#: Corners per 10 000 analysis pixels below which a scene is textureless.
LOW_TEXTURE = 2.0
#: Mean luma below which (with contrast under :data:`DARK_CONTRAST`) a scene is dark.
DARK_LUMA = 30.0
DARK_CONTRAST = 40.0
#: Variance of the Laplacian (3x3-smoothed reduced copy) under which a
#: textured scene counts as blurred (a photograph blurred by sigma 3 px at
#: 400 px wide scores 10-25; sharp ones 100-260).
BLURRED = 25.0
#: Minimum-eigenvalue floor of a corner (grey levels squared per pixel, 3x3 block).
CORNER_FLOOR = 40.0
#: Consensus a channel's correspondences must reach to be used.
MIN_CONSENSUS = 12
MIN_CONSENSUS_RATIO = 0.25
#: Consecutive frames on which the preferred channel must fail (its pairs
#: fail the check, or the analyzer's fit fails) before the channel that
#: replaced it is kept for :data:`HOLD_FRAMES` frames without retrying it.
FAILS_TO_HOLD = 3
HOLD_FRAMES = 15
#: ECC correlation at which direct alignment is trusted: in a textured scene
#: the descriptor channels are the better judges of a poor alignment, so the
#: bar is higher there.
DIRECT_TRUST = 0.75
DIRECT_TRUST_TEXTURED = 0.9
#: Frames a new scene class must last before its thresholds apply.
SCENE_FRAMES = 5
#: Analysed side of the reduced copy the scene is measured on.
MEASURE_SIDE = 240


@dataclass(frozen=True)
class SceneMeasure:
    """What :func:`measure_scene` found: ``texture`` (corners per 10 000 px),
    ``light`` (mean luma), ``contrast`` (p99 - p1 grey levels), ``sharpness``
    (variance of the Laplacian) and the resulting ``kind`` (``textured``,
    ``blurred``, ``low-texture`` or ``dark``)."""

    texture: float
    light: float
    contrast: float
    sharpness: float
    kind: str


def measure_scene(gray: np.ndarray) -> SceneMeasure:
    """Texture, light, contrast and sharpness of one analysis frame (see the module docstring)."""
    g = as_gray(gray)
    f = MEASURE_SIDE / max(g.shape)
    small = cv2.resize(g, (max(8, int(g.shape[1] * f)), max(8, int(g.shape[0] * f))),
                       interpolation=cv2.INTER_AREA) if f < 1 else g
    sm = cv2.GaussianBlur(small, (3, 3), 0).astype(np.float32)
    eig = cv2.cornerMinEigenVal(sm, 3)
    # local maxima above the floor (each corner counted once)
    peaks = (eig >= CORNER_FLOOR) & (eig >= cv2.dilate(eig, np.ones((5, 5), np.uint8)))
    texture = 1e4 * float(np.count_nonzero(peaks)) / small.size
    p1, p99 = np.percentile(small, (1, 99))
    light = float(small.mean())
    contrast = float(p99 - p1)
    sharp = float(cv2.Laplacian(sm, cv2.CV_32F).var())
    if light < DARK_LUMA and contrast < DARK_CONTRAST:
        kind = "dark"
    elif texture < LOW_TEXTURE:
        kind = "low-texture"
    elif sharp < BLURRED:
        kind = "blurred"
    else:
        kind = "textured"
    return SceneMeasure(texture, light, contrast, sharp, kind)


def ladder(kind: str, available) -> list[str]:
    """Channels to try, in order, for a scene of ``kind`` (only the ``available`` ones).

    KLT first (it tracks what few corners a poor scene has, and is checked),
    then direct alignment (trusted in a textured scene only at a correlation of
    :data:`DIRECT_TRUST_TEXTURED`, see :func:`direct_trust`), then the
    descriptor channels.
    """
    feats = [c for c in FEATURE_CHANNELS if c in available]
    order = feats[:1] + ["direct"] + feats[1:]
    return [c for c in order if c in available]


def direct_trust(kind: str) -> float:
    """ECC correlation direct alignment must reach to be used in a scene of ``kind``."""
    return DIRECT_TRUST_TEXTURED if kind == "textured" else DIRECT_TRUST


def consensus(c: Correspondences) -> int:
    """Pairs of ``c`` consistent with one similarity (RANSAC, 2 px), or 0 when fewer than
    :data:`MIN_CONSENSUS` or than :data:`MIN_CONSENSUS_RATIO` of the pairs."""
    n = len(c)
    if n < MIN_CONSENSUS:
        return 0
    _, inl = cv2.estimateAffinePartial2D(c.src, c.dst, method=cv2.RANSAC, ransacReprojThreshold=2.0,
                                         maxIters=200, confidence=0.99)
    if inl is None:
        return 0
    k = int(inl.sum())
    return k if (k >= MIN_CONSENSUS and k >= MIN_CONSENSUS_RATIO * n) else 0


@CHANNELS.register("auto")
class AutoChannel:
    """Chooses among the registered channels per frame (see the module docstring)."""

    name = "auto"

    def __init__(self, cfg: ChannelConfig | None = None):
        self.cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        self._channels: dict = {}
        self._missing: dict[str, str] = {}
        self.reset()

    def __repr__(self) -> str:
        return f"AutoChannel(current={self.current!r})"

    # -- channels ---------------------------------------------------------------

    def _get(self, name: str):
        """The channel ``name``, built on first use; None when it cannot be built here."""
        if name in self._missing:
            return None
        ch = self._channels.get(name)
        if ch is None:
            try:
                ch = CHANNELS.get(name)(replace(self.cfg, name=name))
            except (OptionError, ImportError, RuntimeError, OSError) as exc:
                self._missing[name] = str(exc)
                log.info("auto channel: %s unavailable (%s)", name, exc)
                return None
            self._channels[name] = ch
        return ch

    def available(self) -> list[str]:
        """Channels auto may use (those not known to be unbuildable here)."""
        names = list(FEATURE_CHANNELS) + ["direct"]
        return [n for n in names if n in CHANNELS and n not in self._missing]

    # -- protocol ---------------------------------------------------------------

    def reset(self) -> None:
        for ch in self._channels.values():
            ch.reset()
        self._prev: np.ndarray | None = None
        self._frame = 0
        self._fed: dict[str, int] = {}
        self.current = ""
        self.last_used = ""
        self._hold = 0
        self._kind = ""
        self._kind_new = ""
        self._kind_count = 0
        self._fails = 0
        self._pref = ""
        self._barren = 0
        self.scene: SceneMeasure | None = None

    def _scene_kind(self, m: SceneMeasure) -> str:
        if not self._kind:
            self._kind = m.kind
        elif m.kind != self._kind:
            self._kind_count = self._kind_count + 1 if m.kind == self._kind_new else 1
            self._kind_new = m.kind
            if self._kind_count >= SCENE_FRAMES:
                self._kind, self._kind_count = m.kind, 0
        else:
            self._kind_count = 0
        return self._kind

    def _run(self, name: str, g: np.ndarray) -> Correspondences | None:
        ch = self._get(name)
        if ch is None:
            return None
        if self._fed.get(name) == self._frame - 1 and self._prev is not None:
            c = ch.step(g)
        elif self._prev is not None:
            c = ch.pair(self._prev, g)
        else:
            c = ch.step(g)
        self._fed[name] = self._frame
        return c

    def _quality(self, name: str, c: Correspondences, kind: str) -> tuple[bool, int]:
        """(usable, consensus size) of a channel's answer."""
        if name == "direct":
            ch = self._channels.get("direct")
            cc = getattr(ch, "last_correlation", float("nan"))
            return (len(c) > 0 and cc >= direct_trust(kind)), 0
        k = consensus(c)
        return k > 0, k

    def step(self, gray: np.ndarray) -> Correspondences:
        g = as_gray(gray)
        self.scene = measure_scene(g)
        kind = self._scene_kind(self.scene)
        order = ladder(kind, self.available())
        self._pref = pref = order[0] if order else ""
        if self._hold > 0 and self.current in order and self.current != pref:
            order.remove(self.current)
            order.insert(0, self.current)
            self._hold -= 1
        if self._barren and self._barren % HOLD_FRAMES:
            # nothing has been usable lately (a blank wall, a lens cap): keep
            # the per-frame cost down to the preferred channel and direct
            # alignment, with the whole ladder again every HOLD_FRAMES frames
            order = [n for n in order if n in (pref, "direct", self.current)]
        chosen = (order[0] if order else "", Correspondences.empty(0))
        if self._prev is None or self._prev.shape != g.shape:
            if order:
                chosen = (order[0], self._run(order[0], g) or Correspondences.empty(0))
        else:
            best, best_k = None, -1
            usable = False
            for name in order:
                c = self._run(name, g)
                if c is None:
                    continue
                ok, k = self._quality(name, c, kind)
                if ok:
                    chosen, usable = (name, c), True
                    break
                # nothing usable: hand the analyzer the most consistent feature
                # pairs (it will fail them, or fall back); never an untrusted
                # direct guess
                if name != "direct" and (k, len(c)) > (best_k, len(best[1]) if best else -1):
                    best, best_k = (name, c), k
            else:
                if best is not None:
                    chosen = best
            if order and order[0] == pref:
                self._count(chosen[0] == pref)
            self._barren = 0 if usable else self._barren + 1
        used, result = chosen
        self.current = self.last_used = used
        self._prev = g.copy()
        self._frame += 1
        return result

    def _count(self, pref_ok: bool) -> None:
        """Consecutive failures of the preferred channel; enough of them hold the next one."""
        self._fails = 0 if pref_ok else self._fails + 1
        if self._fails >= FAILS_TO_HOLD:
            self._hold, self._fails = HOLD_FRAMES, 0

    def feedback(self, report) -> None:
        """Take the analyzer's verdict on the last step (a :class:`~steadyframe.types.FrameReport`):
        a failed fit counts as a failure of the channel that produced the pairs (the
        preferred channel moves towards being replaced; a held replacement is dropped)."""
        if report.status == FitStatus.FIRST or not self.last_used or report.status == FitStatus.OK:
            return
        if self.last_used == self._pref:
            self._count(False)
        else:
            self._hold = 0

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        self.reset()
        self.step(gray_a)
        return self.step(gray_b)
