"""Reading: :func:`open_source`, :func:`probe`, :func:`read_frames`."""

from __future__ import annotations

from fractions import Fraction
from typing import Iterator

import numpy as np

from ._frame import Frame, VideoInfo
from ._sources import open_backend

__all__ = ["VideoSource", "open_source", "probe", "read_frames"]


class VideoSource:
    """An opened video source: a context manager and an iterable of :class:`Frame`.

    Build it with :func:`open_source`.  Opening already probes the source (one
    frame is decoded), so every attribute is valid before iteration starts.

    Attributes
    ----------
    path : str
        The source as given (file path, folder, ``"camera 0"``, URL).
    width, height : int
        Frame size as displayed (after the display rotation is applied); every
        yielded ``Frame.image`` has shape ``(height, width, 3)``.
    fps : float
        Average frame rate.
    frame_count : int or None
        Total frames the source declares (not reduced by ``start``); None when
        unknown.  The number actually decoded may be lower for a damaged file
        (see ``decode_errors``).
    time_base : fractions.Fraction or None
        Unit of ``Frame.pts``.
    rotation : int
        Counter-clockwise degrees (0/90/180/270) applied to make frames upright.
    has_audio, is_live : bool
    rereadable : bool
        Whether a second pass (a new iteration, or opening it again) reads
        the same frames: regular files and image folders, not pipes,
        devices, cameras or URLs (see :class:`VideoInfo`).
    codec : str
    duration : float or None
    decode_errors : list of str
        Problems met while decoding (corrupt packets, truncation); filled during
        iteration and reset when a new pass starts.  Iteration never raises
        because of damaged data once the first frame was decoded: it records
        the problem here and stops (or skips the damaged packet).
    """

    def __init__(self, src, *, start: int = 0, fps: float | None = None):
        if start < 0:
            from ..types import OptionError

            raise OptionError(f"start must be >= 0, got {start}")
        self._backend = open_backend(src, fps=fps)
        self.start = int(start)
        info: VideoInfo = self._backend.info
        self.info = info
        self.path: str = info.path
        self.width: int = info.width
        self.height: int = info.height
        self.fps: float = info.fps
        self.frame_count: int | None = info.frame_count
        self.time_base: Fraction | None = info.time_base
        self.rotation: int = info.rotation
        self.has_audio: bool = info.has_audio
        self.is_live: bool = info.is_live
        self.rereadable: bool = info.rereadable
        self.codec: str = info.codec
        self.duration: float | None = info.duration
        self.decode_errors: list[str] = []
        self._closed = False

    def __iter__(self) -> Iterator[Frame]:
        """Yield frames from ``start`` to the end.

        A file can be iterated again (it is re-opened); a live source only once.
        Each new pass clears ``decode_errors``.
        """
        return self.frames()

    def frames(self, *, planes: bool = False) -> Iterator[Frame]:
        """Yield frames from ``start`` to the end, as iterating the source does.

        ``planes=True`` asks for the decoded pictures as I420 planes
        (``Frame.yuv``) instead of BGR where the picture allows it (yuv420p,
        even size, no display rotation); ``Frame.image`` then converts on
        demand.  It saves the colour conversions of a decode -> warp -> encode
        chain.
        """
        if self._closed:
            raise ValueError(f"{self.path}: source is closed")
        self.decode_errors = []
        return self._backend.frames(self.start, self.decode_errors, planes)

    def audio_feed(self):
        """The audio of a source that is read only once (pipe, device, URL), as
        an ``AudioFeed`` filled while the video is read, for
        ``VideoSink(audio_from=source)``; None when the source has no audio,
        or can be re-read (a file: the sink opens it again)."""
        feed = getattr(self._backend, "audio_feed", None)
        return feed() if feed is not None else None

    def close(self) -> None:
        """Release the file or device (idempotent)."""
        if not self._closed:
            self._closed = True
            self._backend.close()

    def __enter__(self) -> "VideoSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"VideoSource({self.path!r}, {self.width}x{self.height}, {self.fps:.3f} fps, "
                f"frames={self.frame_count}, rotation={self.rotation})")


def open_source(src, *, start: int = 0, fps: float | None = None) -> VideoSource:
    """Open a video source for reading.

    Parameters
    ----------
    src : str, os.PathLike or int
        A video file FFmpeg can read (mp4, mkv, avi, mov, webm ...; h264, hevc,
        mjpeg, ffv1, vp9 ...), a folder of image files (natural sort order:
        ``f2.png`` before ``f10.png``), an int camera index, a ``/dev/video*``
        path, or a URL (rtsp/rtmp/udp/srt are live; http(s) is read with PyAV,
        falling back to ``cv2.VideoCapture``).
    start : int, optional
        Index of the first frame to yield; earlier frames are decoded and
        dropped (exact for variable frame rate).  ``Frame.index`` keeps counting
        from the source's first frame.
    fps : float, optional
        Frame rate for an image folder (default 30); ignored for videos.

    Returns
    -------
    VideoSource
        Probed and ready; use it as ``with open_source(p) as src: for f in src``.

    Raises
    ------
    InputError
        One-line message naming the source: missing file, folder without
        images, not a video, no video stream, no video frames, or corrupt with
        not a single decodable frame.
    OptionError
        ``start`` is negative.
    """
    return VideoSource(src, start=start, fps=fps)


def probe(src, *, fps: float | None = None) -> VideoInfo:
    """Describe a source without iterating it.

    Opens the source, decodes at most its first frame (to learn the display
    rotation and check that it decodes), and closes it.

    Parameters
    ----------
    src : str, os.PathLike or int
        As for :func:`open_source`.
    fps : float, optional
        Frame rate for an image folder.

    Returns
    -------
    VideoInfo

    Raises
    ------
    InputError
        As for :func:`open_source`.
    """
    with VideoSource(src, fps=fps) as s:
        return s.info


def read_frames(path, max_frames: int | None = None) -> list[np.ndarray]:
    """Decode a whole source (or its first ``max_frames`` frames) into memory.

    Meant for tests and small clips.

    Parameters
    ----------
    path : str, os.PathLike or int
        As for :func:`open_source`.
    max_frames : int, optional
        Stop after this many frames.

    Returns
    -------
    list of (H, W, 3) uint8 ndarray
        Upright BGR images.
    """
    out: list[np.ndarray] = []
    if max_frames is not None and max_frames <= 0:
        return out
    with open_source(path) as src:
        for f in src:
            out.append(f.image)
            if max_frames is not None and len(out) >= max_frames:
                break
    return out
