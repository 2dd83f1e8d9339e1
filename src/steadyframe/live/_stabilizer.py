""":class:`LiveStabilizer`: frames and timestamps in, stabilized frames out.

A thread-safe wrapper around the streaming :class:`steadyframe.engine.Stabilizer`
with a latency bound (``latency_frames`` future frames), per-frame latency
measurement, rolling live figures and safe reconfiguration between frames.
Everything lives on the instance: two instances never share state.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..config import Config, build_config, with_options
from ..engine import Stabilizer
from ..intensity import motion_displacements
from ..types import FrameReport, OptionError

__all__ = ["LiveFrame", "LiveStabilizer"]

#: Frames over which the rolling figures (fps, latency, intensity) are taken.
WINDOW = 90


@dataclass
class LiveFrame:
    """One stabilized output frame.

    Attributes
    ----------
    image : (H, W, 3) uint8 ndarray
        The stabilized picture.
    transform : (3, 3) float64 ndarray
        Warp applied: maps pixels of the input frame to pixels of ``image``.
    timestamp : float or None
        The timestamp given with the input frame (seconds, any clock).
    latency : float
        Seconds from the frame's arrival (the ``arrival`` given to
        :meth:`LiveStabilizer.push`, else the time ``push`` was called) until
        this output was available: lookahead wait plus processing.
    index : int
        Position of the frame in the current stream (counts from 0 after every
        reset or reconfiguration).
    latency_frames : int
        How many later frames had to arrive before this one came out.
    inliers : int
        Inliers of the motion fit of this frame.
    status : str
        ``ok`` or the fallback used (``direct``, ``predicted``, ``identity`` ...).
    report : FrameReport
    source_index : int or None
        Position in the source (set by :class:`LiveSession`: counts dropped
        frames too); None when fed directly.
    """

    image: np.ndarray
    transform: np.ndarray
    timestamp: float | None
    latency: float
    index: int
    latency_frames: int
    inliers: int
    status: str
    report: FrameReport
    source_index: int | None = None


def _config(preset: str, config: Config | None, latency_frames: int | None, options: dict) -> Config:
    cfg = config if config is not None else build_config(preset, **options)
    if latency_frames is not None:
        if isinstance(latency_frames, bool) or int(latency_frames) != latency_frames or latency_frames < 0:
            raise OptionError(f"latency frames must be an integer >= 0, got {latency_frames!r}")
        cfg = replace(cfg, smooth=replace(cfg.smooth, lookahead=int(latency_frames)))
    elif cfg.smooth.lookahead is None:
        raise OptionError("a live stabilizer needs a lookahead: give latency_frames")
    return cfg


class LiveStabilizer:
    """Stabilize a live stream frame by frame within a latency bound.

    Parameters
    ----------
    preset : str
        Named settings (default ``"realtime"``: small analysis frame, KLT).
    latency_frames : int, optional
        Future frames the smoother may wait for (default 3).  The output for a
        frame comes out when the frame ``latency_frames`` later arrives, so the
        added latency is ``latency_frames / fps`` plus processing.
    config : Config, optional
        Full settings instead of ``preset`` and ``options``.
    **options
        Flat settings (:func:`steadyframe.config.flat_options`), e.g.
        ``channel="orb"``, ``strength=10``, ``smoother="gaussian"``.

    Notes
    -----
    Every public method takes the instance's lock, so one instance may be fed
    by a capture thread while others read :meth:`stats` or call
    :meth:`reconfigure`.  A change of frame size (a camera reconnected at
    another resolution) starts a new stream instead of failing.
    """

    def __init__(self, *, preset: str = "realtime", latency_frames: int | None = 3,
                 config: Config | None = None, **options: Any):
        self._lock = threading.RLock()
        self._cfg = _config(preset, config, latency_frames, options)
        self._stab = Stabilizer(self._cfg)
        self._pending: list[LiveFrame] = []
        self._arrivals: dict[int, float] = {}
        self._frames_in = 0
        self._frames_out = 0
        self._rebuilds = 0
        self._in_times: deque = deque(maxlen=WINDOW)
        self._out_times: deque = deque(maxlen=WINDOW)
        self._latencies: deque = deque(maxlen=WINDOW)
        self._process: deque = deque(maxlen=WINDOW)
        self._disp: deque = deque(maxlen=WINDOW)
        self._last: LiveFrame | None = None
        self._last_inliers = 0
        self._last_status = ""
        self._fallbacks = 0

    # ------------------------------------------------------------------ settings
    @property
    def config(self) -> Config:
        return self._cfg

    @property
    def latency_frames(self) -> int:
        return int(self._cfg.smooth.lookahead)

    @property
    def channel(self) -> str:
        return self._cfg.channel.name

    @property
    def strength(self) -> int:
        return int(self._cfg.smooth.radius)

    def reconfigure(self, **options: Any) -> Config:
        """Change settings (flat options, plus ``latency_frames``) between frames.

        Frames buffered by the old pipeline are finished with the old settings
        and returned by the next :meth:`push`; the new pipeline then starts a
        fresh camera path.  Raises OptionError (settings unchanged) for a bad
        value.
        """
        la = options.pop("latency_frames", None)
        options = {k: v for k, v in options.items() if v is not None}
        with self._lock:
            cfg = _config(self._cfg.preset, with_options(self._cfg, **options), la, {})
            new = Stabilizer(cfg)  # builds every stage: a bad setting raises before anything changes
            self._pending.extend(self._finish(self._stab.flush(), time.monotonic()))
            self._stab = new
            self._cfg = cfg
            self._arrivals.clear()
            self._rebuilds += 1
            return cfg

    def reset(self) -> None:
        """Forget buffered frames and the camera path (a new stream starts)."""
        with self._lock:
            self._stab = Stabilizer(self._cfg)
            self._pending.clear()
            self._arrivals.clear()

    # ------------------------------------------------------------------ frames
    def push(self, frame: np.ndarray, timestamp: float | None = None, *,
             arrival: float | None = None) -> list[LiveFrame]:
        """Add a frame; return the stabilized frames that became ready (usually one).

        ``arrival`` is when the frame was captured on the ``time.monotonic()``
        clock (default: now); latency is measured from it.
        """
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise OptionError(f"frames must be (H, W, 3) uint8 BGR arrays, got {frame.shape} {frame.dtype}")
        now = time.monotonic()
        arrival = now if arrival is None else float(arrival)
        with self._lock:
            out, self._pending = self._pending, []
            size = self._stab.size
            if size is not None and size != (frame.shape[1], frame.shape[0]):
                out.extend(self._finish(self._stab.flush(), now))
                self._stab = Stabilizer(self._cfg)
                self._arrivals.clear()
            idx = self._stab.frames_in
            self._arrivals[idx] = arrival
            t0 = time.perf_counter()
            ready = self._stab.push(frame, timestamp)
            self._process.append(time.perf_counter() - t0)
            self._frames_in += 1
            self._in_times.append(arrival)
            rep = self._stab.last_report
            if idx > 0:
                h, w = frame.shape[:2]
                self._disp.append(float(motion_displacements(rep.motion[None], (h, w))[0]))
            self._last_inliers = int(rep.n_inliers)
            self._last_status = rep.status.value
            if rep.fell_back:
                self._fallbacks += 1
            out.extend(self._finish(ready, time.monotonic()))
            return out

    def process(self, frame: np.ndarray, timestamp: float | None = None, *,
                arrival: float | None = None) -> LiveFrame | None:
        """Like :meth:`push` but returns only the newest ready frame (or None)."""
        out = self.push(frame, timestamp, arrival=arrival)
        return out[-1] if out else None

    def flush(self) -> list[LiveFrame]:
        """End of stream: return every frame still waiting for its lookahead."""
        with self._lock:
            out, self._pending = self._pending, []
            out.extend(self._finish(self._stab.flush(), time.monotonic()))
            self._stab = Stabilizer(self._cfg)
            self._arrivals.clear()
            return out

    def _finish(self, ready, now: float) -> list[LiveFrame]:
        out = []
        for sf in ready:
            arrival = self._arrivals.pop(sf.index, now)
            lat = max(0.0, now - arrival)
            lf = LiveFrame(sf.image, sf.correction, sf.time, lat, sf.index, sf.latency_frames,
                           int(sf.report.n_inliers), sf.report.status.value, sf.report)
            self._frames_out += 1
            self._out_times.append(now)
            self._latencies.append(lat)
            self._last = lf
            out.append(lf)
        return out

    # ------------------------------------------------------------------ figures
    @staticmethod
    def _rate(times) -> float:
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def stats(self) -> dict:
        """Live figures: frames, fps in/out, latency (ms), inliers, intensity ..."""
        from ..intensity import motion_intensity

        with self._lock:
            lat = np.asarray(self._latencies, float) * 1000.0
            proc = np.asarray(self._process, float) * 1000.0
            disp = [d for d in self._disp if math.isfinite(d)]
            return {
                "frames_in": self._frames_in,
                "frames_out": self._frames_out,
                "fps_in": round(self._rate(self._in_times), 2),
                "fps_out": round(self._rate(self._out_times), 2),
                "latency_ms": round(float(lat[-1]), 2) if len(lat) else None,
                "latency_ms_mean": round(float(lat.mean()), 2) if len(lat) else None,
                "latency_ms_p95": round(float(np.percentile(lat, 95)), 2) if len(lat) else None,
                "processing_ms": round(float(np.median(proc)), 2) if len(proc) else None,
                "inliers": self._last_inliers,
                "fit_status": self._last_status,
                "fallbacks": self._fallbacks,
                "mean_displacement_px": round(float(np.mean(disp)), 3) if disp else None,
                "motion_intensity": motion_intensity(disp) if disp else None,
                "channel": self._cfg.channel.name,
                "smoother": self._cfg.smooth.method,
                "strength": int(self._cfg.smooth.radius),
                "latency_frames": int(self._cfg.smooth.lookahead),
                "rebuilds": self._rebuilds,
            }
