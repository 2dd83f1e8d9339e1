"""Live capture: real-time pacing, frame dropping and reconnection with backoff.

:class:`LiveCapture` reads a source in its own thread and keeps only the
newest ``queue_size`` frames: when the consumer cannot keep up the oldest
waiting frame is dropped (and counted) instead of letting a queue grow.
Files and image folders are played at their own frame rate; when a live
source (camera, URL) ends, errors or stalls (no frame within
``read_timeout``) it is reopened after an exponentially growing pause.
Opening and reading happen in a helper thread watched with timeouts, so a
source that hangs inside FFmpeg or OpenCV never hangs the caller.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from ..io import open_source
from ..types import InputError, OptionError

__all__ = ["CapturedFrame", "LiveCapture", "SimulatedCamera", "describe_source"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CapturedFrame:
    """A frame as the capture thread received it.

    ``captured`` is ``time.monotonic()`` at reception (latency is measured from
    it); ``time`` is the source's timestamp in seconds (None if unknown);
    ``index`` counts every frame received, dropped ones included.
    """

    image: np.ndarray
    index: int
    time: float | None
    captured: float


class SimulatedCamera:
    """A camera made of frames in memory (or a callable making an iterable).

    ``frames`` is a list of images or a zero-argument callable returning an
    iterable of images (called again at every (re)connection).  Played live
    at ``fps``: a simulated camera for tests and demos.  When the frames run
    out the camera counts as disconnected (and is reconnected), unless
    ``ends`` is true: then that is the end of the stream, as for a file.
    """

    def __init__(self, frames: list | Callable[[], Iterable[np.ndarray]], fps: float = 30.0,
                 label: str = "simulated camera", *, ends: bool = False):
        self.frames = frames
        self.fps = float(fps)
        self.label = label
        self.ends = bool(ends)

    def open(self) -> Iterable[np.ndarray]:
        return self.frames() if callable(self.frames) else iter(self.frames)


def describe_source(src) -> str:
    if isinstance(src, SimulatedCamera):
        return src.label
    if isinstance(src, int) or (isinstance(src, str) and src.isdigit() and not os.path.exists(src)):
        return f"camera {int(src)}"
    return os.fspath(src) if isinstance(src, os.PathLike) else str(src)


class _Connection:
    """One opening of the source, read by its own daemon thread."""

    def __init__(self, owner: "LiveCapture", gen: int):
        self.owner, self.gen = owner, gen
        self.opened = threading.Event()
        self.ended = threading.Event()
        self.error: str | None = None
        self.eof = False
        self.frames = 0
        self.info: dict = {}
        self.last_frame = time.monotonic()
        self.thread = threading.Thread(target=self._run, name=f"steadyframe-capture-{gen}", daemon=True)

    def _run(self) -> None:
        owner = self.owner
        source = None
        try:
            src = owner.src
            if isinstance(src, SimulatedCamera):
                it = iter(src.open())
                self.info = {"fps": src.fps, "live": not src.ends, "width": None, "height": None}
                timed = False
            else:
                source = open_source(src, fps=owner.folder_fps)
                self.info = {"fps": source.fps, "live": source.is_live, "width": source.width,
                             "height": source.height}
                it = iter(source)
                timed = True
            if owner.stale(self.gen):
                return
            self.last_frame = time.monotonic()
            self.opened.set()
            pace = owner.pace if owner.pace is not None else (timed is False or not self.info["live"])
            fps = owner.fps or self.info["fps"] or 30.0
            t0 = None
            first_t = None
            n = 0
            for item in it:
                if owner.stale(self.gen):
                    return
                if timed:
                    image, ts = item.image, item.time
                else:
                    image, ts = np.asarray(item), None
                if pace:
                    now = time.monotonic()
                    if t0 is None:
                        t0, first_t = now, ts
                    if ts is not None and first_t is not None and owner.fps is None:
                        due = t0 + (ts - first_t) / owner.speed
                    else:
                        due = t0 + n / fps / owner.speed
                    if due > now and owner.sleep(due - now):
                        return
                    self.last_frame = time.monotonic()  # waiting for the frame's time is no stall
                if ts is None:
                    ts = n / fps if pace or not timed else None
                n += 1
                self.frames += 1
                self.last_frame = time.monotonic()
                if not owner.deliver(self.gen, image, ts):
                    return
            self.eof = True
        except InputError as exc:
            self.error = str(exc)
        except Exception as exc:  # a backend failing mid-stream: reconnect, never crash
            self.error = f"{describe_source(owner.src)}: {type(exc).__name__}: {' '.join(str(exc).split())}"
        finally:
            if source is not None:
                try:
                    source.close()
                except Exception:
                    pass
            self.ended.set()


class LiveCapture:
    """Read a source in the background, keeping only the newest frames.

    Parameters
    ----------
    src : int, str, os.PathLike or SimulatedCamera
        Camera index, ``/dev/video*`` path, RTSP/HTTP URL, video file or image
        folder (anything :func:`steadyframe.io.open_source` opens).
    loop : bool
        Play a file again from the start when it ends (otherwise its end is
        the end of the capture).
    pace : bool, optional
        Deliver frames at the source's frame rate (default: yes for files,
        folders and simulated cameras; live sources pace themselves).
    fps : float, optional
        Pace at this rate instead of the source's timestamps.
    folder_fps : float, optional
        Frame rate of an image folder (default 30).
    queue_size : int
        Frames kept waiting for the consumer (1 or 2); older ones are dropped.
    open_timeout, read_timeout : float
        Seconds to wait for the source to open, and for the next frame, before
        the attempt counts as failed (a stall).
    max_reconnects : int, optional
        Give up after this many failed reconnections in a row (None: never).
    backoff : (float, float)
        First and largest pause between reconnections; the pause doubles after
        every failure and is reset by a connection that delivers frames.
    """

    def __init__(self, src, *, loop: bool = False, pace: bool | None = None, fps: float | None = None,
                 folder_fps: float | None = None, queue_size: int = 2, open_timeout: float = 10.0,
                 read_timeout: float = 5.0, max_reconnects: int | None = None,
                 backoff: tuple[float, float] = (0.5, 8.0), speed: float = 1.0):
        if not 1 <= int(queue_size) <= 8:
            raise OptionError(f"queue size must be 1..8 frames, got {queue_size}")
        if open_timeout <= 0 or read_timeout <= 0:
            raise OptionError("open and read timeouts must be > 0 seconds")
        if fps is not None and fps <= 0:
            raise OptionError(f"fps must be > 0, got {fps}")
        self.src = src
        self.label = describe_source(src)
        self.loop = bool(loop)
        self.pace = pace
        self.fps = fps
        self.folder_fps = folder_fps
        self.speed = float(speed)
        self.open_timeout = float(open_timeout)
        self.read_timeout = float(read_timeout)
        self.max_reconnects = max_reconnects
        self.backoff = (float(backoff[0]), float(backoff[1]))
        self._q: deque = deque()
        self._qsize = int(queue_size)
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._gen = 0
        self._conn: _Connection | None = None
        self._thread: threading.Thread | None = None
        self.state = "idle"
        self.last_error: str | None = None
        self.frames_in = 0
        self.dropped = 0
        self.reconnects = 0
        self.connections = 0
        self.info: dict = {}
        self._in_times: deque = deque(maxlen=90)

    # ----------------------------------------------------------------- control
    def start(self) -> "LiveCapture":
        """Open the source (raise InputError if it cannot be opened) and start reading."""
        if self._thread is not None:
            return self
        conn = self._connect()
        err = self._await_open(conn)
        if err is not None:
            self._stop.set()
            self.state = "failed"
            self.last_error = err
            raise InputError(err)
        self.info = dict(conn.info)
        self.state = "running"
        self._thread = threading.Thread(target=self._supervise, args=(conn,), name="steadyframe-capture",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop reading (idempotent); a blocked backend thread is abandoned, not waited for."""
        self._stop.set()
        with self._cv:
            self._gen += 1
            self._cv.notify_all()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self.state not in ("ended", "failed"):
            self.state = "closed"

    def __enter__(self) -> "LiveCapture":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def finished(self) -> bool:
        """True once no more frames will come (end of file, gave up, closed) and none wait."""
        with self._cv:
            return self.state in ("ended", "failed", "closed") and not self._q

    # ----------------------------------------------------------------- frames
    def get(self, timeout: float | None = None) -> CapturedFrame | None:
        """The oldest waiting frame, waiting up to ``timeout`` s; None if none came."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            while not self._q:
                if self.state in ("ended", "failed", "closed"):
                    return None
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cv.wait(left if left is not None else 0.5)
            return self._q.popleft()

    def __iter__(self):
        while True:
            f = self.get(timeout=0.25)
            if f is None:
                if self.finished:
                    return
                continue
            yield f

    def stats(self) -> dict:
        with self._cv:
            times = list(self._in_times)
        fps = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        return {"source": self.label, "state": self.state, "frames_captured": self.frames_in,
                "dropped": self.dropped, "reconnects": self.reconnects, "capture_fps": round(fps, 2),
                "last_error": self.last_error}

    # ----------------------------------------------------------------- internals (connection side)
    def stale(self, gen: int) -> bool:
        return self._stop.is_set() or gen != self._gen

    def sleep(self, seconds: float) -> bool:
        """Pause; True when the capture was stopped meanwhile."""
        return self._stop.wait(seconds)

    def deliver(self, gen: int, image: np.ndarray, ts: float | None) -> bool:
        now = time.monotonic()
        with self._cv:
            if gen != self._gen or self._stop.is_set():
                return False
            if len(self._q) >= self._qsize:
                self._q.popleft()
                self.dropped += 1
            self._q.append(CapturedFrame(image, self.frames_in, ts, now))
            if self.info.get("width") is None:
                self.info["width"], self.info["height"] = int(image.shape[1]), int(image.shape[0])
            self.frames_in += 1
            self._in_times.append(now)
            self._cv.notify_all()
        return True

    def _connect(self) -> _Connection:
        with self._cv:
            self._gen += 1
            conn = _Connection(self, self._gen)
        self._conn = conn
        self.connections += 1
        conn.thread.start()
        return conn

    def _await_open(self, conn: _Connection) -> str | None:
        """Wait for ``conn`` to open; the error text, or None when it is delivering."""
        deadline = time.monotonic() + self.open_timeout
        while not self._stop.is_set():
            if conn.opened.is_set():
                return None
            if conn.ended.is_set():
                return conn.error or f"{self.label}: source ended before delivering a frame"
            if time.monotonic() >= deadline:
                with self._cv:
                    self._gen += 1  # abandon the hung attempt
                return f"{self.label}: timed out after {self.open_timeout:g} s opening the source"
            conn.ended.wait(0.05)
        return "stopped"

    def _supervise(self, conn: _Connection) -> None:
        failures = 0
        pause = self.backoff[0]
        try:
            while not self._stop.is_set():
                reason = self._watch(conn)
                if self._stop.is_set():
                    break
                if reason is None:  # clean end of a file
                    if self.loop and not self.info.get("live", False):
                        conn = self._connect()
                        err = self._await_open(conn)
                        if err is None:
                            continue
                        reason = err
                    else:
                        self._set_state("ended")
                        return
                if conn.frames > 0:
                    failures, pause = 0, self.backoff[0]
                # a live source dropped, stalled or failed: reconnect with backoff
                while not self._stop.is_set():
                    self.last_error = reason
                    if self.max_reconnects is not None and failures >= self.max_reconnects:
                        log.warning("%s; giving up after %d reconnection attempt(s)", reason, failures)
                        self._set_state("failed")
                        return
                    log.warning("%s; reconnecting in %.1f s", reason, pause)
                    self._set_state("reconnecting")
                    if self._stop.wait(pause):
                        return
                    pause = min(self.backoff[1], pause * 2)
                    failures += 1
                    self.reconnects += 1
                    conn = self._connect()
                    err = self._await_open(conn)
                    if err is None:
                        self._set_state("running")
                        break
                    reason = err
        finally:
            if self.state not in ("ended", "failed"):
                self._set_state("closed")

    def _set_state(self, state: str) -> None:
        with self._cv:
            self.state = state
            self._cv.notify_all()

    def _watch(self, conn: _Connection) -> str | None:
        """Wait while ``conn`` delivers; None at a clean end of a file, else why it failed."""
        while not self._stop.is_set():
            if conn.ended.wait(0.05):
                if conn.error:
                    return conn.error
                if conn.eof and not self.info.get("live", False):
                    return None
                return f"{self.label}: stream ended"
            if time.monotonic() - max(conn.last_frame, 0.0) > self.read_timeout:
                with self._cv:
                    self._gen += 1  # abandon the stalled reader
                return f"{self.label}: no frame for {self.read_timeout:g} s (source stalled)"
        return "stopped"
