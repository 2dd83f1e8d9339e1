"""A running live stabilization: capture -> LiveStabilizer -> viewers and recorder."""

from __future__ import annotations

import logging
import os
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..io import VideoSink, check_output_path
from ..sinks import ThreadedVideo
from ..types import OptionError, SteadyframeError
from ._capture import LiveCapture
from ._stabilizer import LiveStabilizer

__all__ = ["FrameHub", "LiveSession", "record_codec"]

log = logging.getLogger(__name__)

CHANNELS_OUT = ("raw", "stabilized")


class _Feed:
    """Newest frame of one stream, JPEG-encoded at most once, on demand."""

    def __init__(self, name: str, quality: int):
        self.name = name
        self.quality = int(quality)
        self.cv = threading.Condition()
        self.image: np.ndarray | None = None
        self.seq = 0
        self.closed = False
        self._enc = threading.Lock()
        self._jpeg: bytes | None = None
        self._jpeg_seq = -1
        self.requests = 0
        self.viewers = 0
        self.frames_sent = 0

    def publish(self, image: np.ndarray) -> None:
        with self.cv:
            self.image = image
            self.seq += 1
            self.cv.notify_all()

    def close(self) -> None:
        with self.cv:
            self.closed = True
            self.cv.notify_all()

    def jpeg(self, seq: int, image: np.ndarray) -> bytes:
        with self._enc:
            if self._jpeg_seq != seq:
                ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
                self._jpeg = buf.tobytes() if ok else b""
                self._jpeg_seq = seq
            return self._jpeg  # type: ignore[return-value]

    def latest(self) -> tuple[int, bytes] | None:
        with self.cv:
            seq, img = self.seq, self.image
        return None if img is None else (seq, self.jpeg(seq, img))

    def next(self, after: int, timeout: float) -> tuple[int, bytes] | None:
        """The first frame newer than ``after`` (waiting up to ``timeout``), else None."""
        with self.cv:
            if not self.cv.wait_for(lambda: self.closed or (self.seq > after and self.image is not None),
                                    timeout):
                return None
            if self.closed and not (self.seq > after and self.image is not None):
                return None
            seq, img = self.seq, self.image
        return seq, self.jpeg(seq, img)

    def stats(self) -> dict:
        with self.cv:
            return {"requests": self.requests, "viewers": self.viewers, "frames_sent": self.frames_sent,
                    "frames_published": self.seq}


class FrameHub:
    """The raw and stabilized streams as viewers see them."""

    def __init__(self, quality: int = 80):
        self.feeds = {name: _Feed(name, quality) for name in CHANNELS_OUT}

    def __getitem__(self, name: str) -> _Feed:
        return self.feeds[name]

    def close(self) -> None:
        for f in self.feeds.values():
            f.close()

    def stats(self) -> dict:
        return {name: f.stats() for name, f in self.feeds.items()}


def record_codec(path) -> str:
    """Codec for a recording from its extension: mjpeg for .avi, else h264."""
    return "mjpeg" if Path(os.fspath(path)).suffix.lower() == ".avi" else "h264"


class _Recorder:
    """Writes stabilized frames to ``path`` (atomically) from a background thread.

    The file is opened at the first frame, at that frame's size; later frames
    of another size (a reconnected camera) are resized to it.
    """

    def __init__(self, path, fps: float):
        self.path = path
        self.codec = record_codec(path)
        check_output_path(path, codec=self.codec)
        self.fps = fps
        self.out: ThreadedVideo | None = None
        self.size: tuple[int, int] | None = None
        self.t0: float | None = None

    @property
    def frames(self) -> int:
        return self.out.submitted if self.out is not None else 0

    def write(self, image: np.ndarray, t: float) -> None:
        if self.out is None:
            h, w = image.shape[:2]
            sink = VideoSink(self.path, width=w, height=h, fps=self.fps, time_base=Fraction(1, 1000),
                             codec=self.codec, preset="ultrafast", crf=23)
            self.out = ThreadedVideo([sink], lambda item: sink.write(item[0], pts=item[1]), depth=4)
            self.size, self.t0 = (w, h), t
        if (image.shape[1], image.shape[0]) != self.size:
            image = cv2.resize(image, self.size, interpolation=cv2.INTER_AREA)
        self.out.submit((image, int(round((t - self.t0) * 1000))))

    def close(self) -> None:
        if self.out is not None:
            self.out.close()

    def abort(self) -> None:
        if self.out is not None:
            self.out.abort()


class LiveSession:
    """Capture, stabilize and publish a live stream until it ends or :meth:`stop`.

    Parameters
    ----------
    source : int, str, os.PathLike, SimulatedCamera or LiveCapture
        What to read (see :class:`LiveCapture`).
    stabilizer : LiveStabilizer, optional
        Default: ``LiveStabilizer(preset=preset, latency_frames=latency_frames, **options)``.
    record : path, optional
        Save the stabilized stream here (h264 for .mp4/.mkv/.mov, mjpeg for .avi).
    max_frames, duration : optional
        Stop after this many processed frames / seconds.
    capture : dict, optional
        Keyword arguments of :class:`LiveCapture` (loop, queue_size, timeouts ...).
    keep : bool
        Keep every stabilized LiveFrame in ``self.outputs`` (tests, short runs).

    Notes
    -----
    Timestamps given to the stabilizer are capture times (``time.monotonic()``)
    so ``LiveFrame.timestamp`` and the recording's timing follow the real
    arrival of frames, dropped frames leaving gaps.
    """

    def __init__(self, source, *, stabilizer: LiveStabilizer | None = None, preset: str = "realtime",
                 latency_frames: int = 3, record=None, max_frames: int | None = None,
                 duration: float | None = None, capture: dict | None = None, jpeg_quality: int = 80,
                 keep: bool = False, **options: Any):
        self.stabilizer = stabilizer or LiveStabilizer(preset=preset, latency_frames=latency_frames, **options)
        self.capture = source if isinstance(source, LiveCapture) else LiveCapture(source, **(capture or {}))
        self.hub = FrameHub(jpeg_quality)
        self.record_path = record
        self._recorder: _Recorder | None = None
        if record is not None:
            src = source.src if isinstance(source, LiveCapture) else source
            check_output_path(record, src if isinstance(src, (str, os.PathLike)) else None,
                              codec=record_codec(record))
        self.max_frames = max_frames
        self.duration = duration
        self.keep = keep
        self.outputs: list = []
        self.frames_processed = 0
        self.error: str | None = None
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._started: float | None = None
        self._settings_lock = threading.Lock()
        self._src_index: dict[float, int] = {}

    # ---------------------------------------------------------------- control
    def start(self) -> "LiveSession":
        """Open the source (InputError if it cannot) and start processing in a thread."""
        self.capture.start()
        if self.record_path is not None:
            self._recorder = _Recorder(self.record_path, self.capture.info.get("fps") or 30.0)
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="steadyframe-live", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the end; True when the session has finished."""
        return self._done.wait(timeout)

    def close(self, timeout: float = 10.0) -> None:
        """Stop, finish the recording, release the source (idempotent)."""
        self.stop()
        if self._thread is not None:
            self._thread.join(timeout)
        self.capture.close()
        self.hub.close()

    def __enter__(self) -> "LiveSession":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def running(self) -> bool:
        return self._thread is not None and not self._done.is_set()

    # ---------------------------------------------------------------- settings
    def apply(self, *, channel: str | None = None, strength: int | None = None,
              smoother: str | None = None) -> dict:
        """Switch channel / smoothing strength on the running pipeline (between frames).

        Returns the new settings; raises OptionError for a bad value.
        """
        if strength is not None:
            try:
                strength = int(strength)
            except (TypeError, ValueError):
                raise OptionError(f"strength must be an integer number of frames, got {strength!r}") from None
            if not 0 <= strength <= 200:
                raise OptionError(f"strength must be 0..200 frames, got {strength}")
        if channel is not None:
            from ..features import CHANNELS

            if channel not in CHANNELS.names():
                raise OptionError(f"unknown channel {channel!r}; choose one of: {', '.join(CHANNELS.names())}")
        with self._settings_lock:
            self.stabilizer.reconfigure(channel=channel, strength=strength, smoother=smoother)
        s = self.stabilizer.stats()
        return {"channel": s["channel"], "strength": s["strength"], "smoother": s["smoother"],
                "latency_frames": s["latency_frames"]}

    # ---------------------------------------------------------------- figures
    def stats(self) -> dict:
        s = self.stabilizer.stats()
        c = self.capture.stats()
        s.update(c)
        s["frames_processed"] = self.frames_processed
        s["running"] = self.running
        s["error"] = self.error
        s["uptime_s"] = round(time.monotonic() - self._started, 2) if self._started else 0.0
        s["streams"] = self.hub.stats()
        s["recording"] = str(self.record_path) if self.record_path is not None else None
        s["frames_recorded"] = self._recorder.frames if self._recorder else 0
        w, h = self.capture.info.get("width"), self.capture.info.get("height")
        img = self.hub["raw"].image
        if w is None and img is not None:
            h, w = img.shape[:2]
        s["width"], s["height"] = w, h
        return s

    # ---------------------------------------------------------------- worker
    def _emit(self, outs) -> None:
        for lf in outs:
            lf.source_index = self._src_index.pop(lf.timestamp, None)
            self.hub["stabilized"].publish(lf.image)
            if self._recorder is not None:
                self._recorder.write(lf.image, lf.timestamp if lf.timestamp is not None else time.monotonic())
            if self.keep:
                self.outputs.append(lf)

    def _run(self) -> None:
        ok = False
        try:
            while not self._stop.is_set():
                if self.duration is not None and time.monotonic() - self._started >= self.duration:
                    break
                cf = self.capture.get(timeout=0.2)
                if cf is None:
                    if self.capture.finished:
                        if self.capture.state == "failed":
                            self.error = self.capture.last_error
                        break
                    continue
                self.hub["raw"].publish(cf.image)
                self._src_index[cf.captured] = cf.index
                self._emit(self.stabilizer.push(cf.image, cf.captured, arrival=cf.captured))
                self.frames_processed += 1
                if self.max_frames is not None and self.frames_processed >= self.max_frames:
                    break
            self._emit(self.stabilizer.flush())
            ok = True
        except SteadyframeError as exc:
            self.error = str(exc)
            log.error("%s", exc)
        except Exception as exc:  # never let the worker die silently
            self.error = f"live pipeline failed: {type(exc).__name__}: {exc}"
            log.exception("live pipeline failed")
        finally:
            self.capture.close()
            if self._recorder is not None:
                try:
                    if ok or self._recorder.frames:
                        self._recorder.close()
                    else:
                        self._recorder.abort()
                except (SteadyframeError, ValueError) as exc:
                    self.error = self.error or str(exc)
            self.hub.close()
            self._done.set()
