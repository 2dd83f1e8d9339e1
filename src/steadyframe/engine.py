"""The stabilization engine: one streaming core behind every way of running.

::

    frame ─▶ MotionAnalyzer ─▶ PathFollower (smoother + border policy) ─▶ Renderer ─▶ sinks
              motion per frame   correction per frame, ``lookahead`` late   picture

* :class:`PathFollower` turns inter-frame motions into corrections.  With a
  finite ``lookahead`` it emits the correction of frame ``t`` when the motion
  of frame ``t + lookahead`` arrives (the smoother's stream and the border
  policy's zoom stream); with ``lookahead=None`` it waits for the whole clip
  and plans it at once (the smoother's offline result, the border policy's
  clip-wide zoom).  Both run the same per-frame maths.
* :class:`Stabilizer` chains analysis, the follower and the renderer for
  frames pushed one at a time (live, one-pass files).
* :func:`plan_clip` is the follower over a whole clip's motions (two-pass
  files, re-rendering from a transforms log).

Nothing here grows with the length of a stream: reports leave with their
frames (and through an optional callback).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from .analysis import MotionAnalyzer
from .config import Config, build_config
from .render import PLAN_BATCH, BorderPolicy, Renderer, make_border
from .smoothing import make_smoother
from .trajectory import clamp_corrections, corrections, from_params, to_params
from .types import FrameReport, OptionError, SteadyframeError
from .warp import linear_scale, zoom_matrix

__all__ = ["PathPlan", "PathStep", "PathFollower", "plan_clip", "Stabilizer", "StabilizedFrame",
           "stream_lookahead", "one_pass_lookahead", "file_lookahead", "auto_crop", "check_config"]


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

    @classmethod
    def from_steps(cls, steps: list["PathStep"]) -> "PathPlan":
        if not steps:
            e = np.zeros((0, 3, 3))
            return cls(e, e.copy(), e.copy(), np.zeros(0))
        return cls(np.stack([s.trajectory for s in steps]), np.stack([s.smoothed for s in steps]),
                   np.stack([s.correction for s in steps]), np.array([s.zoom for s in steps], dtype=np.float64))


@dataclass
class PathStep:
    """The follower's decision for one frame (see :class:`PathPlan` for the meanings)."""

    index: int
    trajectory: np.ndarray
    smoothed: np.ndarray
    correction: np.ndarray
    zoom: float


def weak_radius(radius: int) -> int:
    """Radius of the lightly smoothed path that crop policies fall back on: half the smoother's.

    It removes shake faster than about ``radius / 2.5`` frames a cycle (vibration,
    impacts, footsteps) while following slower sway, so it needs little zoom.
    """
    return max(1, int(radius) // 2)


#: Crop of the ``l1`` path with a bounded lookahead when none is set (the whole clip is not known).
STREAM_CROP = 0.9


def auto_crop(motions: np.ndarray, size: tuple[int, int], *, radius: int, max_zoom: float) -> float:
    """The least crop (kept fraction of each side) that a Gaussian path of ``radius`` needs.

    That path is one that fits the crop, so the L1-optimal path under the same
    crop is at least as smooth in the L1 sense; clamped so that the zoom
    stays within ``[1, max_zoom]``.
    """
    from .smoothing.gaussian import gaussian_corrections
    from .warp import required_zoom

    W, _ = clamp_corrections(gaussian_corrections(motions, size, radius), size)
    need = required_zoom(W, size)
    z = float(np.clip(np.max(need[np.isfinite(need)], initial=1.0), 1.0, max_zoom))
    return min(1.0 / z, 1.0 - 2.0 / min(size))


def _next_trajectory(C: np.ndarray, motion: np.ndarray) -> np.ndarray:
    c = motion @ C
    return c / c[2, 2] if abs(c[2, 2]) > 1e-12 else c


def stream_lookahead(cfg: Config) -> int:
    """Future frames a stream waits for: ``cfg.smooth.lookahead``, else the smoother's lag, else its radius."""
    if cfg.smooth.lookahead is not None:
        return int(cfg.smooth.lookahead)
    lag = make_smoother(cfg.smooth).lag
    return int(cfg.smooth.radius if lag is None else lag)


def one_pass_lookahead(cfg: Config) -> int | None:
    """Lookahead of a single-decode run that gives the whole-clip result, or None.

    A window smoother needs only ``lag`` future frames, and a border policy
    its own ``lag`` more (none for ``black``, ``replicate``, ``reflect``); an
    explicit ``lookahead`` is a bounded run by request.  A recursive or global
    smoother (``kalman``, ``l1``) or a clip-wide zoom needs the whole path:
    None (analyze, plan, then decode again to render).
    """
    if cfg.smooth.lookahead is not None:
        return int(cfg.smooth.lookahead)
    border = _border_of(cfg)
    smoother = make_smoother(cfg.smooth)
    lag = _path_lag(smoother, weak_smoother(cfg, smoother, border))
    if lag is None or border.needs_whole_path:
        return None
    # (a policy that looks ahead gets room to work out a few frames at a time)
    return int(lag + border.lag + PLAN_BATCH) if border.lag else int(lag)


def file_lookahead(cfg: Config) -> int | None:
    """Lookahead of a run over a file (one that can be read again), or None for two passes.

    One pass only where the border policy decides each frame as it comes: a
    policy that looks ahead gives the same result in two passes without
    holding that many decoded frames (and, measured, faster on short clips).
    """
    la = one_pass_lookahead(cfg)
    if la is not None and cfg.smooth.lookahead is None and _border_of(cfg).lag:
        return None
    return la


def _border_of(cfg: Config, size: tuple[int, int] = (2, 2)) -> BorderPolicy:
    """The border policy ``cfg`` names, with its settings, for ``size`` frames."""
    return make_border(cfg.render.border, size, max_zoom=cfg.render.max_zoom, radius=max(1, cfg.smooth.radius),
                       zoom_cost=cfg.render.zoom_cost)


def weak_smoother(cfg: Config, smoother, border: BorderPolicy):
    """The lightly smoothed path's smoother for a policy that fits the path into its crop, or None.

    None also for a smoother that plans its own corrections (``l1``) or holds
    the camera still (easing would let a locked camera drift).
    """
    if not getattr(border, "uses_weak_path", False) or getattr(smoother, "plans_corrections", False) \
            or getattr(smoother, "holds_still", False):
        return None
    from .config import SmoothConfig

    return make_smoother(SmoothConfig(method="gaussian", radius=weak_radius(cfg.smooth.radius)))


def _path_lag(smoother, weak) -> int | None:
    """Future frames the smoothed paths (the smoother's, and the weak one if any) depend on; None: all."""
    lags = [smoother.lag] + ([weak.lag] if weak is not None else [])
    return None if any(v is None for v in lags) else int(max(lags))


def check_config(cfg: Config) -> None:
    """Build every stage of ``cfg`` once, so a bad setting fails before any work (one-line OptionError).

    A channel whose libraries or weights cannot load is reported as an
    OptionError too.
    """
    from .features import make_channel
    from .motion.estimators import check_estimator

    make_smoother(cfg.smooth)
    make_border(cfg.render.border, (2, 2))
    check_estimator(cfg.fit.model, cfg.fit.estimator)
    try:
        make_channel(cfg.channel)
    except SteadyframeError:
        raise
    except Exception as exc:  # a channel whose libraries or weights fail to load
        raise OptionError(f"channel {cfg.channel.name!r} cannot start: {type(exc).__name__}: {exc}") from None


class PathFollower:
    """Inter-frame motions in, per-frame corrections out.

    Parameters
    ----------
    cfg : Config
        Smoother (``cfg.smooth``) and border policy (``cfg.render``).
    size : (int, int)
        Frame size ``(width, height)``.
    lookahead : int or None
        Future frames the smoother may see; None plans the whole clip at
        :meth:`flush`.
    """

    def __init__(self, cfg: Config, size: tuple[int, int], lookahead: int | None):
        self.size = (int(size[0]), int(size[1]))
        self.lookahead = lookahead
        diag = float(np.hypot(*self.size))
        ms = cfg.smooth.max_shift
        self._clamp = dict(max_shift=ms / diag if ms > 1 else ms, max_angle_deg=cfg.smooth.max_angle)
        self._extra = zoom_matrix(1.0 + cfg.render.extra_zoom / 100.0, self.size) if cfg.render.extra_zoom else None
        self.smoother = make_smoother(cfg.smooth)
        self.border: BorderPolicy = _border_of(cfg, self.size)
        self._plans = bool(getattr(self.smoother, "plans_corrections", False))
        # a border policy that fits the path into its crop gets a lightly smoothed path beside it
        self._weak = weak_smoother(cfg, self.smoother, self.border)
        # a lookahead that covers the paths' window follows them exactly with just that window; the
        # border policy plans with the rest (the offline result once that covers its own lag)
        path_lookahead, border_lookahead = lookahead, None
        path_lag = _path_lag(self.smoother, self._weak)
        if lookahead is not None and not self._plans and path_lag is not None and self.border.lag \
                and lookahead >= path_lag:
            path_lookahead, border_lookahead = path_lag, lookahead - path_lag
        if self._plans:  # a path planned under the crop constraint (l1): motions in, corrections out
            from .smoothing.l1_crop import DOF

            self._dof = DOF[cfg.fit.model]
            self._crop = cfg.smooth.crop_ratio or (STREAM_CROP if lookahead is not None else None)
            self._auto_radius = max(1, cfg.smooth.radius // 2)
            self._max_zoom = cfg.render.max_zoom
            self._motions: list[np.ndarray] = []
            self._stream = None if lookahead is None else self.smoother.correction_stream(
                self.size, crop=self._crop, dof=self._dof, lookahead=int(lookahead))
        else:
            self._stream = None if lookahead is None else self.smoother.stream(int(path_lookahead))
        if self._weak is not None:
            self._weak_stream = None if lookahead is None else self._weak.stream(int(path_lookahead))
        self._zooms = None if lookahead is None else self.border.stream(border_lookahead)
        self._pending: deque = deque()  # (index, C, smoothed, scale) of frames the border policy has not decided
        self._C = np.eye(3)
        self._angle = 0.0
        self._waiting: deque = deque()   # (index, C) of frames whose smoothed path is not out yet
        self._params: list[np.ndarray] = []  # whole-clip mode only
        self.frames_in = 0

    @property
    def trajectory(self) -> np.ndarray:
        """The newest frame's trajectory (frame 0 to it), (3, 3)."""
        return self._C.copy()

    def push(self, motion: np.ndarray | None) -> list[PathStep]:
        """Add the next frame's motion from the previous frame (None or ignored for the first)."""
        if self.frames_in > 0:
            self._C = _next_trajectory(self._C, np.asarray(motion, dtype=np.float64))
        p = to_params(self._C[None], self.size)[0]
        p[2] += 2 * math.pi * round((self._angle - p[2]) / (2 * math.pi))  # keep the angle continuous
        self._angle = p[2]
        self._waiting.append((self.frames_in, self._C.copy()))
        first = self.frames_in == 0
        self.frames_in += 1
        if self._plans:
            m = None if first else np.asarray(motion, dtype=np.float64)
            if self._stream is None:
                if m is not None:
                    self._motions.append(m)
                return []
            return self._planned(self._stream.push(m))
        if self._stream is None:
            self._params.append(p)
            return []
        weak = self._weak_stream.push(p) if self._weak is not None else None
        return self._steps(self._stream.push(p), weak)

    def flush(self) -> list[PathStep]:
        """End of the clip: the corrections of every frame still waiting."""
        if self._stream is not None:
            if self._plans:
                steps = self._planned(self._stream.flush())
            else:
                steps = self._steps(self._stream.flush(),
                                    self._weak_stream.flush() if self._weak is not None else None)
            return steps + self._decided(self._zooms.flush())
        if not self._waiting:
            return []
        C = np.stack([c for _, c in self._waiting])
        if self._plans:
            motions = np.stack(self._motions) if self._motions else np.zeros((0, 3, 3))
            crop = self._crop or auto_crop(motions, self.size, radius=self._auto_radius, max_zoom=self._max_zoom)
            W = self.smoother.corrections(motions, self.size, crop=crop, dof=self._dof)
            self._motions.clear()
            S = np.linalg.inv(zoom_matrix(1.0 / crop, self.size)) @ W @ C
            weak = None
        else:
            P = np.stack(self._params)
            S = from_params(self.smoother.smooth(P), self.size)
            W, _ = clamp_corrections(corrections(C, S), self.size, **self._clamp)
            weak = None
            if self._weak is not None:
                weak, _ = clamp_corrections(corrections(C, from_params(self._weak.smooth(P), self.size)), self.size,
                                            **self._clamp)
        planned_scale = linear_scale(W) if self._plans else None
        W, zoom = self.border.plan(W, weak)
        zoom = np.asarray(zoom, dtype=np.float64)
        if self._plans:  # the planned window's own scale: 1 / crop, give or take its proximity limit
            zoom = zoom * planned_scale
        if self._extra is not None:
            W = self._extra[None] @ W
            zoom = zoom * self._extra[0, 0]
        steps = [PathStep(i, c, s, w, float(z)) for (i, c), s, w, z in zip(self._waiting, S, W, zoom)]
        self._waiting.clear()
        self._params.clear()
        return steps

    def _planned(self, ready) -> list[PathStep]:
        decided = []
        unzoom = np.linalg.inv(zoom_matrix(1.0 / self._crop, self.size))
        for idx, W in ready:
            i, C = self._waiting.popleft()
            assert i == idx, (i, idx)
            self._pending.append((i, C, unzoom @ W @ C, float(linear_scale(W[None])[0])))
            decided += self._zooms.push(W)  # the crop keeps borders out: a safety net only
        return self._decided(decided)

    def _decided(self, decided) -> list[PathStep]:
        """Steps of the earliest pending frames, from the border policy's ``(correction, zoom)`` decisions."""
        out = []
        for W, zoom in decided:
            i, C, S, scale = self._pending.popleft()
            W, zoom = self._extended(W, zoom)
            out.append(PathStep(i, C, S, W, zoom * scale))
        return out

    def _extended(self, W: np.ndarray, zoom: float) -> tuple[np.ndarray, float]:
        if self._extra is None:
            return W, zoom
        return self._extra @ W, zoom * float(self._extra[0, 0])

    def _correction(self, ps, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        S = from_params(np.asarray(ps)[None], self.size)[0]
        W = S @ np.linalg.inv(C)
        return S, clamp_corrections(W / W[2, 2], self.size, **self._clamp)[0][0]

    def _steps(self, ready, weak=None) -> list[PathStep]:
        decided = []
        for n, (idx, ps) in enumerate(ready):
            i, C = self._waiting.popleft()
            assert i == idx, (i, idx)
            S, W = self._correction(ps, C)
            Ww = None
            if weak is not None:
                assert weak[n][0] == idx, (weak[n][0], idx)
                Ww = self._correction(weak[n][1], C)[1]
            self._pending.append((i, C, S, 1.0))
            decided += self._zooms.push(W, Ww)
        return self._decided(decided)


def plan_clip(motions: Iterable[np.ndarray] | np.ndarray, size: tuple[int, int], cfg: Config) -> PathPlan:
    """The whole clip's plan from its inter-frame ``motions`` ((N-1, 3, 3): frame i to i+1).

    Offline (``cfg.smooth.lookahead`` None) the smoother sees the whole path;
    otherwise each frame sees ``lookahead`` future frames, as a live run would.
    """
    follower = PathFollower(cfg, size, cfg.smooth.lookahead)
    steps = follower.push(None)
    for m in motions:
        steps += follower.push(m)
    return PathPlan.from_steps(steps + follower.flush())


@dataclass
class StabilizedFrame:
    """One output frame of :class:`Stabilizer`.

    ``correction`` maps input pixels of frame ``index`` to ``image``'s pixels
    (``image`` is None when the stabilizer does not render); ``payload`` is
    what was pushed with the frame; ``latency_frames`` is how many frames
    after this one had to arrive first.
    """

    image: np.ndarray | None
    index: int
    time: float | None
    correction: np.ndarray
    report: FrameReport
    latency_frames: int = 0
    trajectory: np.ndarray | None = None
    smoothed: np.ndarray | None = None
    zoom: float = 1.0
    payload: Any = None


class Stabilizer:
    """Stabilizes frames pushed one at a time, with a bounded lookahead.

    Parameters
    ----------
    config : Config, optional
        Full settings; else ``preset`` with flat ``options`` on top
        (:func:`steadyframe.config.build_config`).
    render : bool
        Warp each frame (``StabilizedFrame.image``); False leaves the warping
        to the caller (``StabilizedFrame.correction``), e.g. in another thread.
    on_report : callable, optional
        Called with each frame's :class:`FrameReport` as soon as it is analysed.

    The output for frame ``t`` is returned by the ``push`` of frame
    ``t + lookahead`` (:attr:`lookahead`, from ``cfg.smooth.lookahead``, else
    the smoother's window), or by :meth:`flush` at the end.  Holds at most
    ``lookahead + 1`` frames.  Not thread-safe: one instance per stream.

    Examples
    --------
    >>> import numpy as np
    >>> from steadyframe import Stabilizer
    >>> stab = Stabilizer(lookahead=2, radius=4)
    >>> rng = np.random.default_rng(0)
    >>> frames = [rng.integers(0, 255, (90, 120, 3), dtype=np.uint8) for _ in range(4)]
    >>> out = [f for fr in frames for f in stab.push(fr)] + stab.flush()
    >>> [f.index for f in out]
    [0, 1, 2, 3]
    """

    def __init__(self, config: Config | None = None, *, preset: str = "default", render: bool = True,
                 on_report: Callable[[FrameReport], None] | None = None, **options: Any):
        self.cfg = config if config is not None else build_config(preset, **options)
        self.render = render
        self.on_report = on_report
        self.lookahead = stream_lookahead(self.cfg)
        check_config(self.cfg)  # a bad setting fails here, not at the first frame
        self._renderer = Renderer(make_border(self.cfg.render.border, (2, 2)))
        self.reset()

    def reset(self) -> None:
        """Start a new stream: drop buffered frames, the trajectory and the frame size."""
        self._analyzer: MotionAnalyzer | None = None
        self._follower: PathFollower | None = None
        self._buffer: deque = deque()
        self._shown: deque = deque(maxlen=getattr(self._renderer.policy, "neighbours", 0))
        self.size: tuple[int, int] | None = None
        self.frames_in = 0
        self.last_report: FrameReport | None = None

    def _start(self, frame: np.ndarray) -> None:
        h, w = frame.shape[:2]
        self.size = (w, h)
        self._analyzer = MotionAnalyzer(self.cfg, w, h)
        self._follower = PathFollower(self.cfg, self.size, self.lookahead)
        self._renderer = Renderer(self._follower.border, interpolation=self.cfg.render.interpolation)
        self._shown = deque(maxlen=getattr(self._renderer.policy, "neighbours", 0))

    def prepare(self, frame: np.ndarray) -> np.ndarray:
        """Analysis frame of ``frame`` (stateless; for preparing frames in another thread)."""
        if self._analyzer is None:
            self._start(frame)
        return self._analyzer.prepare(frame)

    def push(self, frame: np.ndarray, time_s: float | None = None, *, gray: np.ndarray | None = None,
             payload: Any = None) -> list[StabilizedFrame]:
        """Add the next frame (BGR or grey); return the frames that became ready, in order.

        ``gray`` may carry the frame's analysis frame from :meth:`prepare`;
        ``payload`` travels with the frame to its output (a decoded frame
        object, for instance, that the caller renders itself).
        """
        if self._analyzer is None:
            self._start(frame)
        elif self.size != (frame.shape[1], frame.shape[0]):
            raise OptionError(f"frame size changed from {self.size[0]}x{self.size[1]} to "
                              f"{frame.shape[1]}x{frame.shape[0]}; call reset()")
        rep = self._analyzer.analyze(frame, self.frames_in, time_s, gray=gray)
        self.last_report = rep
        if self.on_report is not None:
            self.on_report(rep)
        self._buffer.append([frame if self.render else None, time_s, rep, payload, None])
        self.frames_in += 1
        steps = self._follower.push(rep.motion)
        if self.render and self._renderer.fills:  # a filling renderer warps waiting frames by their trajectory
            self._buffer[-1][4] = self._follower.trajectory
        return self._emit(steps)

    def flush(self) -> list[StabilizedFrame]:
        """Return every frame still buffered (end of stream)."""
        return self._emit(self._follower.flush()) if self._follower is not None else []

    def _neighbours(self, st: PathStep) -> list:
        """Frames around ``st`` (shown ones and those waiting), warped into its output, nearest first."""
        M = st.correction @ st.trajectory
        past = [(img, M @ np.linalg.inv(C)) for img, C in reversed(self._shown)]
        ahead = [(b[0], M @ np.linalg.inv(b[4])) for b in self._buffer if b[0] is not None and b[4] is not None]
        near = []
        for k in range(max(len(past), len(ahead))):
            near += past[k:k + 1] + ahead[k:k + 1]
        return near

    def _emit(self, steps: list[PathStep]) -> list[StabilizedFrame]:
        out = []
        for st in steps:
            frame, t, rep, payload, _ = self._buffer.popleft()
            img = None
            if self.render:
                fills = self._renderer.fills
                img = self._renderer.render(frame, st.correction,
                                            neighbours=self._neighbours(st) if fills else None)[0]
                if fills:
                    self._shown.append((frame, st.trajectory))
            out.append(StabilizedFrame(img, st.index, t, st.correction, rep,
                                       latency_frames=self.frames_in - 1 - st.index, trajectory=st.trajectory,
                                       smoothed=st.smoothed, zoom=st.zoom, payload=payload))
        return out
