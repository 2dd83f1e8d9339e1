"""The stabilization pipeline: offline two-pass runs and the streaming stabilizer.

Offline (``lookahead=None``): pass 1 decodes the video and measures inter-frame
motion (:class:`~steadyframe.analysis.MotionAnalyzer`); the whole trajectory
is smoothed; pass 2 decodes again, warps and encodes.  Memory holds a few
frames and the per-frame reports, never the video.

Streaming (:class:`Stabilizer`): the same stages with a smoother that sees at
most ``lookahead`` future frames; output lags input by exactly ``lookahead``.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

import numpy as np

from .analysis import MotionAnalyzer
from .config import Config
from .smoothing import make_smoother
from .trajectory import accumulate, clamp_corrections, corrections, from_params, to_params
from .transforms_log import TransformsLog
from .types import FitStatus, FrameReport, OptionError
from .warp import crop_zooms, required_zoom, warp_frame, warp_i420, zoom_matrix

__all__ = [
    "PathPlan",
    "plan_path",
    "analyze_frames",
    "render_frames",
    "summarize",
    "Stabilizer",
    "StabilizedFrame",
]

log = logging.getLogger(__name__)

Progress = Callable[[str, int, "int | None"], None]


def _no_progress(stage: str, done: int, total: int | None) -> None:
    return None


# --------------------------------------------------------------------------- planning


@dataclass
class PathPlan:
    """Trajectory, smoothed path and per-frame corrections of one clip.

    All arrays have one row per frame: ``trajectory[i]`` maps frame 0 to frame
    i; ``correction[i]`` (zoom included) maps input frame i to output frame i.
    """

    trajectory: np.ndarray
    smoothed: np.ndarray
    correction: np.ndarray
    zoom: np.ndarray


def _render_border(border: str) -> str:
    return "replicate" if border in ("crop", "adaptive") else border


def plan_path(motions: np.ndarray, size: tuple[int, int], cfg: Config) -> PathPlan:
    """Smooth the trajectory of ``motions`` ((N-1, 3, 3)) and derive corrections.

    Uses the whole path when ``cfg.smooth.lookahead`` is None, otherwise only
    ``lookahead`` future frames per output frame (as a live run would).
    """
    C = accumulate(motions)
    P = to_params(C, size)
    smoother = make_smoother(cfg.smooth)
    Ps = smoother.smooth(P) if cfg.smooth.lookahead is None else smoother.causal(P, cfg.smooth.lookahead)
    S = from_params(Ps, size)
    W, _ = clamp_corrections(corrections(C, S), size)
    zoom = np.ones(len(W))
    if cfg.render.border in ("crop", "adaptive"):
        zoom = np.asarray(crop_zooms(W, size, mode=cfg.render.border, max_zoom=cfg.render.max_zoom,
                                     radius=max(1, cfg.smooth.radius)), dtype=np.float64)
        W = np.stack([zoom_matrix(z, size) @ w for z, w in zip(zoom, W)])
    return PathPlan(C, S, W, zoom)


# --------------------------------------------------------------------------- passes


def analyze_frames(frames: Iterable, cfg: Config, size: tuple[int, int], *,
                   progress: Progress = _no_progress, total: int | None = None) -> list[FrameReport]:
    """Pass 1: one report per frame of ``frames`` (objects with ``image``, ``index``, ``time``).

    Frames with a ``luma`` attribute (:class:`steadyframe.io.Frame`) are
    analysed from it, so that planes decoded as I420 need no conversion.
    """
    analyzer = MotionAnalyzer(cfg, *size)
    reports: list[FrameReport] = []
    for n, fr in enumerate(frames):
        luma = getattr(fr, "luma", None)
        reports.append(analyzer.analyze(fr.image if luma is None else luma, n, fr.time))
        progress("analyze", n + 1, total)
    return reports


def warp_picture(fr, correction: np.ndarray, border: str, *, planes: bool) -> tuple[np.ndarray, bool]:
    """A source frame warped by ``correction``: ``(I420 planes, True)`` when the
    frame carries planes (``fr.yuv``) and ``planes`` is true, else ``(BGR image, False)``."""
    yuv = getattr(fr, "yuv", None)
    if planes and yuv is not None:
        return warp_i420(yuv, correction, border), True
    return warp_frame(fr.image, correction, border), False


def render_frames(frames: Iterable, plan: PathPlan, cfg: Config) -> Iterator[tuple[object, np.ndarray]]:
    """Pass 2: ``(source_frame, stabilized_image)`` for each frame of ``frames``.

    Frames beyond the planned ones (a decoder that yields more on the second
    pass) reuse the last correction, so frames in always equal frames out.
    """
    border = _render_border(cfg.render.border)
    last = len(plan.correction) - 1
    for n, fr in enumerate(frames):
        W = plan.correction[min(n, last)]
        yield fr, warp_frame(fr.image, W, border)


# --------------------------------------------------------------------------- summary


def _displacement(m: np.ndarray, size: tuple[int, int]) -> float:
    w, h = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = m @ c
    return float(np.hypot(*(p[:2] / p[2] - c[:2])))


def _roughness(track: np.ndarray) -> float:
    """RMS second difference of a centre track (N, 2), px/frame^2: shake, not pans."""
    if len(track) < 3:
        return 0.0
    d2 = np.diff(track, n=2, axis=0)
    return float(np.sqrt(np.mean(np.sum(d2 ** 2, axis=1))))


def summarize(reports: list[FrameReport], plan: PathPlan, size: tuple[int, int], *,
              seconds: float, channel: str) -> dict:
    """The run's one-screen summary (also the ``--json`` document)."""
    from .intensity import motion_intensity

    n = len(reports)
    statuses = {s.value: 0 for s in FitStatus}
    for r in reports:
        statuses[r.status.value] += 1
    fitted = [r for r in reports[1:] if r.status == FitStatus.OK]
    disp = [_displacement(r.motion, size) for r in reports[1:]]
    w, h = size

    def centre_track(mats):
        c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
        p = mats @ c
        return p[:, :2] / p[:, 2:3]

    raw = centre_track(plan.trajectory)
    # camera motion left in the output: the corrected trajectory
    out = centre_track(np.einsum("nij,njk->nik", plan.correction, plan.trajectory))
    shift = np.hypot(*(centre_track(plan.correction) - centre_track(np.tile(np.eye(3), (len(raw), 1, 1)))).T)
    fell_back = sum(1 for r in reports if r.fell_back)
    return {
        "frames": n,
        "seconds": round(seconds, 3),
        "fps": round(n / seconds, 2) if seconds > 0 else None,
        "channel": channel,
        "mean_keypoints": round(float(np.mean([r.n_keypoints for r in reports])), 1) if n else 0.0,
        "mean_inliers": round(float(np.mean([r.n_inliers for r in fitted])), 1) if fitted else 0.0,
        "fell_back": fell_back,
        "status_counts": {k: v for k, v in statuses.items() if v},
        "mean_displacement_px": round(float(np.mean(disp)), 3) if disp else 0.0,
        "motion_intensity": motion_intensity(disp) if disp else "low",
        "roughness_in_px": round(_roughness(raw), 3),
        "roughness_out_px": round(_roughness(out), 3),
        "mean_correction_px": round(float(np.mean(shift)), 3) if len(shift) else 0.0,
        "max_zoom": round(float(np.max(plan.zoom)), 4) if len(plan.zoom) else 1.0,
    }


def make_log(reports, plan: PathPlan, header: dict, summary: dict) -> TransformsLog:
    return TransformsLog(header=header, reports=reports, trajectory=plan.trajectory,
                         smoothed=plan.smoothed, correction=plan.correction, zoom=plan.zoom,
                         summary=summary)


# --------------------------------------------------------------------------- streaming


@dataclass
class StabilizedFrame:
    """One output frame of :class:`Stabilizer`.

    ``correction`` maps input pixels of frame ``index`` to ``image``'s pixels;
    ``latency_frames`` is how many frames after this one had to arrive first.
    """

    image: np.ndarray
    index: int
    time: float | None
    correction: np.ndarray
    report: FrameReport
    latency_frames: int = 0
    trajectory: np.ndarray | None = None
    smoothed: np.ndarray | None = None
    zoom: float = 1.0


class Stabilizer:
    """Stabilizes frames pushed one at a time, with a bounded lookahead.

    Parameters
    ----------
    cfg : Config
        Settings; ``cfg.smooth.lookahead`` (None means ``cfg.smooth.radius``)
        bounds the delay: the output for frame ``t`` is returned by the
        ``push`` of frame ``t + lookahead`` (or by :meth:`flush`).

    Notes
    -----
    Holds at most ``lookahead + 1`` frames.  Not thread-safe; use one instance
    per stream (state is reset by :meth:`reset`).  ``crop``/``adaptive``
    borders use a causal zoom that rises at once and relaxes slowly.
    """

    def __init__(self, cfg: Config, *, render: bool = True):
        self.cfg = cfg
        self.render = render
        la = cfg.smooth.lookahead
        self.lookahead = int(cfg.smooth.radius if la is None else la)
        self._smoother = make_smoother(cfg.smooth)
        self.reset()

    def reset(self) -> None:
        """Start a new stream: drop buffered frames, trajectory and history."""
        self._analyzer: MotionAnalyzer | None = None
        self._size: tuple[int, int] | None = None
        self._stream = self._smoother.stream(self.lookahead)
        self._buffer: deque = deque()
        self._C = np.eye(3)
        self._angle = 0.0
        self._count = 0
        self._zoom = 1.0
        self.reports: list[FrameReport] = []

    def push(self, frame: np.ndarray, time_s: float | None = None, *,
             gray: np.ndarray | None = None) -> list[StabilizedFrame]:
        """Add the next frame; return the frames that became ready (zero or one, in order).

        ``gray`` may carry the frame's analysis frame, prepared elsewhere (see
        :meth:`prepare`).  With ``render=False`` the returned frames have
        ``image=None``: the caller warps with ``correction``.
        """
        h, w = frame.shape[:2]
        if self._size is None:
            self._size = (w, h)
            self._analyzer = MotionAnalyzer(self.cfg, w, h)
        elif self._size != (w, h):
            raise OptionError(f"frame size changed from {self._size[0]}x{self._size[1]} to {w}x{h}; call reset()")
        rep = self._analyzer.analyze(frame, self._count, time_s, gray=gray)
        self.reports.append(rep)
        if self._count > 0:
            c = rep.motion @ self._C
            self._C = c / c[2, 2]
        p = to_params(self._C[None], self._size)[0]
        p[2] += 2 * math.pi * round((self._angle - p[2]) / (2 * math.pi))
        self._angle = p[2]
        self._buffer.append((frame, self._count, time_s, self._C.copy(), rep))
        self._count += 1
        return self._emit(self._stream.push(p))

    def prepare(self, frame: np.ndarray) -> np.ndarray:
        """Analysis frame of ``frame`` (stateless; for preparing frames in another thread)."""
        if self._analyzer is None:
            h, w = frame.shape[:2]
            self._size = (w, h)
            self._analyzer = MotionAnalyzer(self.cfg, w, h)
        return self._analyzer.prepare(frame)

    def flush(self) -> list[StabilizedFrame]:
        """Return every frame still buffered (end of stream)."""
        return self._emit(self._stream.flush())

    def _emit(self, ready) -> list[StabilizedFrame]:
        out = []
        for idx, ps in ready:
            frame, i, t, C, rep = self._buffer.popleft()
            assert i == idx, (i, idx)
            S = from_params(np.asarray(ps)[None], self._size)[0]
            W = S @ np.linalg.inv(C)
            W = clamp_corrections(W / W[2, 2], self._size)[0][0]
            border = self.cfg.render.border
            zoom = 1.0
            if border in ("crop", "adaptive"):
                need = float(required_zoom(W[None], self._size)[0])
                self._zoom = zoom = min(self.cfg.render.max_zoom, max(need, 1.0 + 0.97 * (self._zoom - 1.0)))
                W = zoom_matrix(self._zoom, self._size) @ W
            img = warp_frame(frame, W, _render_border(border)) if self.render else None
            out.append(StabilizedFrame(img, i, t, W, rep, latency_frames=self._count - 1 - i,
                                       trajectory=C, smoothed=S, zoom=zoom))
        return out
