"""Backends that turn a source (file, image folder, camera, URL) into frames.

Each backend has an ``info`` (:class:`VideoInfo`) and ``frames(start, errors)``,
a generator of :class:`Frame` that appends problems to ``errors`` instead of
raising once the first frame has been produced.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import stat
import threading
import time
from collections import deque
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import av
import cv2
import numpy as np

from ..types import InputError
from ._frame import Frame, VideoInfo, normalize_rotation, rotate_upright

__all__ = ["open_backend", "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = frozenset(
    {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".jp2", ".pgm", ".ppm", ".pnm", ".exr"}
)
DEFAULT_FPS = 30.0
_LIVE_SCHEMES = ("rtsp", "rtsps", "rtmp", "rtmps", "udp", "rtp", "srt", "tcp")
_URL_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9+.-]*)://")
# Consecutive packets that fail to decode before we give up on a stream.
_MAX_CONSECUTIVE_ERRORS = 25
# Files without a frame count in their header are demuxed once to count
# packets, up to this size.
_COUNT_LIMIT_BYTES = 512 * 1024 * 1024


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _av_reason(err: BaseException) -> str:
    """FFmpeg's error text without the errno and the repeated file name."""
    msg = getattr(err, "strerror", None) or str(err)
    return _one_line(msg)


def _pts_of(vf) -> int | None:
    return vf.pts if vf.pts is not None else vf.best_effort_timestamp


def _fps_of(rate) -> float | None:
    try:
        value = float(rate) if rate is not None else 0.0
    except (TypeError, ZeroDivisionError):
        return None
    return value if value > 0 and np.isfinite(value) else None


# OpenCV's own FFmpeg (the fallback for URLs) logs to stderr unless told not
# to; it reads this once, when it first opens something.  A caller's setting wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


@contextlib.contextmanager
def _quiet_opencv():
    """OpenCV's warnings off while a capture is opened: a failure becomes our one-line InputError."""
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None or not hasattr(log, "getLogLevel"):
        yield
        return
    old = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        log.setLogLevel(old)


# Audio packets a source read only once keeps for a sink (about 90 s of AAC).
_AUDIO_BUFFER_PACKETS = 4096


#: Decoder threads of a file source (0: FFmpeg's choice, frame and slice threads,
#: one per core).  Fixed counts measured no faster on two cores (docs/benchmarks.md,
#: "Codec threading"); the benchmarks set it to compare.
DECODER_THREADS = 0


class AudioFeed:
    """Audio packets of a source that is read only once, handed to a sink as
    the video is demuxed (the source is not opened a second time).

    ``stream`` is the input audio stream (codec parameters, time base);
    :meth:`pop` returns the next packet demuxed so far, or None.
    """

    def __init__(self, stream, buffer: deque):
        self.stream = stream
        self._buf = buffer

    def pop(self):
        try:
            return self._buf.popleft()
        except IndexError:
            return None


# --------------------------------------------------------------------------- files


class PyAVFileSource:
    """A file (or URL) FFmpeg can demux, decoded with PyAV (threaded)."""

    def __init__(self, src: str, *, live: bool = False, open_options: dict | None = None):
        self.src = src
        self._live = live
        self._open_options = open_options or {}
        # held around every call into the container: closing it (from any
        # thread) waits for the demux or decode step in progress, and a
        # reading generator stops at its next step once its container is gone
        self._lock = threading.Lock()
        self._container, self._stream = self._open()
        self._audio_stream = None
        self._audio_buf: deque | None = None
        if not self._rereadable():
            # read once: keep the audio packets as they are demuxed, for a sink
            # that wants them (see audio_feed); bounded, so unread audio is dropped
            audio = [a for a in self._container.streams.audio]
            if audio:
                self._audio_stream = audio[0]
                self._audio_buf = deque(maxlen=_AUDIO_BUFFER_PACKETS)
        self._errors: list[str] = []
        self._packet_count = 0
        self._gen = self._decode()
        self._consumed = False
        try:
            first = self._probe_first_frame()
        except BaseException:
            self.close()
            raise
        s = self._stream
        self.rotation = normalize_rotation(first.rotation)
        w, h = first.width, first.height
        self._coded_size = (w, h)
        if self.rotation in (90, 270):
            w, h = h, w
        fps = _fps_of(s.average_rate) or _fps_of(s.guessed_rate) or _fps_of(s.base_rate) or DEFAULT_FPS
        frames = int(s.frames or 0)
        if frames <= 0 and not live:
            frames = self._count_packets()
        duration = self._declared_duration()
        self.info = VideoInfo(
            path=src,
            width=int(w),
            height=int(h),
            fps=float(fps),
            frame_count=frames if frames > 0 and not live else None,
            time_base=Fraction(s.time_base) if s.time_base is not None else None,
            rotation=self.rotation,
            has_audio=len(self._container.streams.audio) > 0,
            is_live=live,
            codec=s.codec_context.name or "",
            duration=duration,
            rereadable=self._rereadable(),
        )

    # -- opening and probing
    def _count_packets(self) -> int:
        """Video packets in a file whose header gives no frame count (Matroska).

        Demuxes (does not decode) a second handle; skipped (returns 0, i.e.
        unknown) for files over ``_COUNT_LIMIT_BYTES``.
        """
        try:
            if not os.path.isfile(self.src) or os.path.getsize(self.src) > _COUNT_LIMIT_BYTES:
                return 0
            n = 0
            with av.open(self.src, mode="r", metadata_errors="ignore") as c:
                st = c.streams[self._stream.index]
                for pkt in c.demux(st):
                    if pkt.size:
                        n += 1
            return n
        except (OSError, av.FFmpegError, IndexError):
            return 0

    def _declared_duration(self) -> float | None:
        """Seconds of video the container declares, or None."""
        s, c = self._stream, self._container
        if s.duration and s.time_base is not None:
            return float(s.duration * s.time_base)
        tag = (s.metadata or {}).get("DURATION")  # Matroska per-track tag
        if tag:
            try:
                hh, mm, ss = tag.split(":")
                return int(hh) * 3600 + int(mm) * 60 + float(ss)
            except ValueError:
                pass
        if c.duration and not c.streams.audio:
            return c.duration / av.time_base
        return None

    def _open(self):
        src = self.src
        try:
            container = av.open(src, mode="r", metadata_errors="ignore", **self._open_options)
        except av.error.EOFError as e:
            raise InputError(f"{src}: has no video frames or is truncated ({_av_reason(e)})") from None
        except av.FFmpegError as e:
            if isinstance(e, FileNotFoundError):
                raise InputError(f"{src}: no such file") from None
            raise InputError(f"{src}: not a video, or corrupt ({_av_reason(e)})") from None
        videos = [v for v in container.streams.video if not (v.disposition & av.stream.Disposition.attached_pic)]
        if not videos:
            kinds = ", ".join(sorted({st.type for st in container.streams})) or "none"
            container.close()
            raise InputError(f"{src}: has no video stream (streams found: {kinds})")
        stream = videos[0]
        stream.thread_type = "AUTO"
        stream.codec_context.thread_count = DECODER_THREADS
        return container, stream

    def _probe_first_frame(self):
        """Decode until one frame comes out; raise InputError if none can."""
        for frame in self._gen:
            self._first = frame
            return frame
        if self._errors:
            raise InputError(f"{self.src}: corrupt, no frame could be decoded ({self._errors[0]})")
        raise InputError(f"{self.src}: has no video frames")

    def _decode(self):
        """Raw VideoFrames from the demuxer; problems go to ``self._errors``.

        Frame-threaded decoding (used for speed) drops the pictures an H.264
        style decoder still holds for reordering when the packet after them is
        damaged, typically the partial last packet of a truncated file: the
        worker thread that fails on it never hands them on, and no error
        reaches the caller.  So when a regular file ends with fewer frames
        than it had packets, the tail is decoded again single-threaded from the
        last keyframe (:meth:`_recover_tail`) and the frames found beyond the
        last one yielded come out too.
        """
        container = self._container
        wanted = [self._stream] + ([self._audio_stream] if self._audio_stream is not None else [])
        packets = container.demux(*wanted)
        video_index = self._stream.index
        bad = 0
        self._yielded = 0
        self._last_pts = None
        while True:
            try:
                with self._lock:
                    if self._container is not container:  # closed or reopened meanwhile
                        return
                    packet = next(packets)
            except StopIteration:
                break
            except av.FFmpegError as e:
                self._errors.append(f"reading stopped after packet {self._packet_count}: {_av_reason(e)}")
                # the demuxer gave up before its end-of-stream packet: drain the decoder
                # ourselves, or the frames its threads still hold are lost
                for vf in self._drain(container):
                    self._note(vf)
                    yield vf
                break
            if packet.stream.index != video_index:
                if packet.size and self._audio_buf is not None:
                    self._audio_buf.append(packet)
                continue
            if packet.size:
                self._packet_count += 1
            try:
                with self._lock:
                    if self._container is not container:
                        return
                    frames = packet.decode()
            except av.FFmpegError as e:
                self._errors.append(f"packet {self._packet_count} could not be decoded: {_av_reason(e)}")
                bad += 1
                if bad >= _MAX_CONSECUTIVE_ERRORS:
                    self._errors.append(f"gave up after {bad} undecodable packets in a row")
                    break
                continue
            bad = 0
            for vf in frames:
                self._note(vf)
                yield vf
        # (from the start only when nothing came out: frames without timestamps
        # cannot be told apart from the ones already yielded)
        if (self._yielded < self._packet_count and self._rereadable()
                and (self._last_pts is not None or self._yielded == 0)):
            for vf in self._recover_tail(self._last_pts):
                self._note(vf)
                yield vf

    def _drain(self, container) -> list:
        try:
            with self._lock:
                if self._container is not container:
                    return []
                return self._stream.codec_context.decode(None)
        except av.FFmpegError:
            return []

    def _note(self, vf) -> None:
        self._yielded += 1
        pts = _pts_of(vf)
        if pts is not None and (self._last_pts is None or pts > self._last_pts):
            self._last_pts = pts

    def _rereadable(self) -> bool:
        return not self._live and os.path.isfile(self.src)

    def _recover_tail(self, after_pts):
        """Frames with a timestamp past ``after_pts``, decoded single-threaded.

        Seeks to the keyframe at or before ``after_pts`` (the start when None)
        in a second handle.  Yields nothing when the file cannot be re-read or
        its frames carry no timestamps.  Never raises for damaged data.
        """
        try:
            container = av.open(self.src, mode="r", metadata_errors="ignore")
        except (OSError, av.FFmpegError):
            return
        try:
            st = container.streams[self._stream.index]
            st.thread_type = "NONE"
            st.codec_context.thread_count = 1
            if after_pts is not None:
                try:
                    container.seek(after_pts, stream=st, backward=True, any_frame=False)
                except (OSError, av.FFmpegError):
                    return
            bad = 0
            packets = container.demux(st)
            while bad < _MAX_CONSECUTIVE_ERRORS:
                try:
                    packet = next(packets)
                    frames = packet.decode()
                except StopIteration:
                    return
                except av.FFmpegError:
                    bad += 1
                    continue
                bad = 0
                for vf in frames:
                    pts = _pts_of(vf)
                    if after_pts is None or (pts is not None and pts > after_pts):
                        yield vf
        finally:
            container.close()

    # -- iteration
    def frames(self, start: int, errors: list[str], planes: bool = False) -> Iterator[Frame]:
        if self._consumed:
            if self._live:
                raise InputError(f"{self.src}: a live stream can be iterated only once")
            with self._lock:
                self._container.close()
                self._container, self._stream = self._open()
            self._packet_count = 0
            self._errors = []
            self._gen = self._decode()
            self._first = None
        self._consumed = True
        errors.extend(self._errors)  # problems met while probing
        self._errors = errors
        first, self._first = self._first, None
        decoded = self._gen if first is None else self._chain([first], self._gen)
        rot = self.rotation
        cw, ch = self._coded_size
        tb = self._stream.time_base
        index = -1
        last_time = None
        planes_ok = planes and rot == 0 and cw % 2 == 0 and ch % 2 == 0
        for vf in decoded:
            index += 1
            if index < start:
                continue
            yuv = image = None
            if vf.width != cw or vf.height != ch:  # mid-stream size change: keep one size
                image = vf.to_ndarray(format="bgr24", width=cw, height=ch)
            elif planes_ok and vf.format.name == "yuv420p":
                yuv = vf.to_ndarray()  # packed I420, no colour conversion
            else:
                image = vf.to_ndarray(format="bgr24")
            if image is not None:
                image = rotate_upright(image, rot)
            pts = _pts_of(vf)
            t = float(pts * tb) if pts is not None and tb is not None else None
            if t is not None:
                last_time = t
            if vf.is_corrupt:
                errors.append(f"frame {index} decoded with errors")
            yield Frame(image, index, pts, t, yuv)
        n = index + 1
        declared = self.info.frame_count
        if declared is not None and n < declared:
            errors.append(f"only {n} of the {declared} frames the container declares could be decoded")
        elif last_time is not None and self.info.duration:
            start_t = float(self._stream.start_time * tb) if self._stream.start_time is not None else 0.0
            got = last_time - start_t + 1.0 / self.info.fps
            if self.info.duration - got > max(3.0 / self.info.fps, 0.1):
                errors.append(f"video ends at {got:.2f} s but the container declares "
                              f"{self.info.duration:.2f} s (file truncated or damaged)")

    def audio_feed(self) -> "AudioFeed | None":
        """The audio of a source read only once, packet by packet as the video
        is demuxed; None when there is none (or the source can be re-read:
        open it again for its audio instead)."""
        if self._audio_stream is None or self._audio_buf is None:
            return None
        return AudioFeed(self._audio_stream, self._audio_buf)

    def make_live(self) -> None:
        """Treat the opened source as a stream that can be read only once
        (unknown length, no re-opening)."""
        self._live = True
        self.info = dataclasses.replace(self.info, is_live=True, frame_count=None, rereadable=False)

    @staticmethod
    def _chain(first, rest):
        yield from first
        yield from rest

    def close(self) -> None:
        lock = getattr(self, "_lock", None)
        if lock is None:  # failed before opening
            return
        with lock:
            c, self._container = getattr(self, "_container", None), None
            if c is not None:
                c.close()


# ----------------------------------------------------------------------- image dirs


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


class ImageFolderSource:
    """Sorted image files of a folder, read with OpenCV, at ``fps`` (default 30)."""

    def __init__(self, folder: str, *, fps: float | None = None):
        self.src = folder
        files = [
            e.path
            for e in os.scandir(folder)
            if e.is_file() and os.path.splitext(e.name)[1].lower() in IMAGE_EXTENSIONS
        ]
        if not files:
            raise InputError(f"{folder}: folder has no image files ({', '.join(sorted(IMAGE_EXTENSIONS))})")
        files.sort(key=lambda p: _natural_key(os.path.basename(p)))
        self.files = files
        first = None
        for f in files:
            first = cv2.imread(f, cv2.IMREAD_COLOR)
            if first is not None:
                break
        if first is None:
            raise InputError(f"{folder}: none of its {len(files)} image files could be read")
        fps = float(fps) if fps else DEFAULT_FPS
        self._fps = fps
        self._tb = 1 / Fraction(fps).limit_denominator(1_001_000)
        self.info = VideoInfo(
            path=folder,
            width=int(first.shape[1]),
            height=int(first.shape[0]),
            fps=fps,
            frame_count=len(files),
            time_base=self._tb,
            rotation=0,
            has_audio=False,
            is_live=False,
            codec="images",
            duration=len(files) / fps,
            rereadable=True,
        )

    def frames(self, start: int, errors: list[str], planes: bool = False) -> Iterator[Frame]:
        w, h = self.info.width, self.info.height
        for i in range(max(0, start), len(self.files)):
            f = self.files[i]
            img = cv2.imread(f, cv2.IMREAD_COLOR)
            if img is None:
                errors.append(f"{f}: image could not be read, skipped")
                continue
            if img.shape[:2] != (h, w):
                errors.append(f"{f}: size {img.shape[1]}x{img.shape[0]} differs from {w}x{h}, resized")
                img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
            yield Frame(np.ascontiguousarray(img), i, i, float(i * self._tb))

    def close(self) -> None:
        pass


# ----------------------------------------------------------------- cameras and URLs


class CaptureSource:
    """Camera index, ``/dev/video*`` or URL through ``cv2.VideoCapture``.

    Frames carry wall-clock timestamps in milliseconds since the first frame
    (``time_base`` 1/1000), strictly increasing.
    """

    def __init__(self, src: int | str, *, label: str):
        self.src = label
        with _quiet_opencv():
            self._cap = cv2.VideoCapture(src)
        if not self._cap.isOpened():
            raise InputError(f"{label}: cannot be opened (no such camera or stream)")
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise InputError(f"{label}: opened but delivered no frame")
        self._first = first
        self._t0 = time.monotonic()
        self._lock = threading.Lock()  # read and release never overlap (see PyAVFileSource)
        fps = _fps_of(self._cap.get(cv2.CAP_PROP_FPS)) or DEFAULT_FPS
        self.info = VideoInfo(
            path=label,
            width=int(first.shape[1]),
            height=int(first.shape[0]),
            fps=fps,
            frame_count=None,
            time_base=Fraction(1, 1000),
            rotation=0,
            has_audio=False,
            is_live=True,
            codec="",
            duration=None,
        )

    def frames(self, start: int, errors: list[str], planes: bool = False) -> Iterator[Frame]:
        index, last = 0, -1
        img = self._first
        self._first = None
        while True:
            if img is None:
                with self._lock:
                    if self._cap is None:  # closed meanwhile
                        return
                    ok, img = self._cap.read()
                if not ok or img is None:
                    return
            pts = max(int(round((time.monotonic() - self._t0) * 1000)), last + 1)
            if index >= start:
                if img.ndim == 2:
                    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
                yield Frame(np.ascontiguousarray(img[:, :, :3]), index, pts, pts / 1000.0)
            last, index, img = pts, index + 1, None

    def close(self) -> None:
        with self._lock:
            cap, self._cap = self._cap, None
            if cap is not None:
                cap.release()


# -------------------------------------------------------------------------- dispatch


def open_backend(src, *, fps: float | None = None):
    """Pick and open the backend for ``src``; raise InputError when it cannot be read."""
    if isinstance(src, (bool, np.bool_)):
        raise InputError(f"{src!r}: not a video source")
    if isinstance(src, (int, np.integer)):
        return CaptureSource(int(src), label=f"camera {int(src)}")
    if isinstance(src, os.PathLike):
        src = os.fspath(src)
    if not isinstance(src, str):
        raise InputError(f"{src!r}: not a video source (expected a path, URL or camera index)")
    m = _URL_RE.match(src)
    if m and m.group(1).lower() != "file":
        scheme = m.group(1).lower()
        live = scheme in _LIVE_SCHEMES
        try:
            backend = PyAVFileSource(src, live=live, open_options={"timeout": (10.0, 10.0)})
        except InputError as pyav_err:
            try:
                return CaptureSource(src, label=src)
            except InputError:
                raise pyav_err from None
        if not live and backend.info.duration is None:  # e.g. an HTTP live stream
            backend.make_live()  # not reopened: a single-client server refuses a second connection
        return backend
    if src.startswith("/dev/video"):
        return CaptureSource(src, label=src)
    if src.isdigit() and not os.path.exists(src):
        return CaptureSource(int(src), label=f"camera {src}")
    try:
        st = os.stat(src)
    except FileNotFoundError:
        raise InputError(f"{src}: no such file or directory") from None
    except OSError as e:
        raise InputError(f"{src}: cannot be read ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        if not os.access(src, os.R_OK | os.X_OK):
            raise InputError(f"{src}: permission denied")
        return ImageFolderSource(src, fps=fps)
    if not os.access(src, os.R_OK):
        raise InputError(f"{src}: permission denied")
    if stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode):
        # a named pipe or a device: read once, as it comes (like a live stream)
        return PyAVFileSource(src, live=True)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{src}: not a regular file, pipe or device")
    if st.st_size == 0:
        raise InputError(f"{src}: empty file (0 bytes), not a video")
    return PyAVFileSource(src)
