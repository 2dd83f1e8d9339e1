"""Plain values of the I/O layer: one decoded frame, and what a probe finds."""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import cv2
import numpy as np

__all__ = ["Frame", "VideoInfo", "rotate_upright", "normalize_rotation"]


class Frame:
    """One decoded, upright video frame.

    Attributes
    ----------
    image : (H, W, 3) uint8 ndarray
        BGR pixels, C-contiguous, already rotated upright (display rotation
        applied), so ``image.shape[:2] == (source.height, source.width)``.
        For a frame decoded as planes (``yuv`` set) the BGR image is converted
        on first access and kept.
    index : int
        0-based position of the frame in the source (counts from the first
        frame of the source, also when ``open_source(start=...)`` skipped some).
    pts : int or None
        Presentation timestamp in ``source.time_base`` units, exactly as stored
        in the container (not shifted to start at 0); None when unknown.
    time : float or None
        ``pts * time_base`` in seconds; None when unknown.
    yuv : (H * 3 // 2, W) uint8 ndarray or None
        The decoded picture as packed I420 planes (Y, then U, then V; 4:2:0,
        limited-range BT.601 as H.264 stores it), when the source was read with
        ``planes=True`` and the picture allowed it (yuv420p, even size, no
        display rotation); None otherwise.
    """

    __slots__ = ("_image", "index", "pts", "time", "yuv")

    def __init__(self, image: np.ndarray | None, index: int, pts: int | None = None,
                 time: float | None = None, yuv: np.ndarray | None = None):
        if image is None and yuv is None:
            raise ValueError("a Frame needs an image or yuv planes")
        self._image = image
        self.index = index
        self.pts = pts
        self.time = time
        self.yuv = yuv

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = cv2.cvtColor(self.yuv, cv2.COLOR_YUV2BGR_I420)
        return self._image

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the picture."""
        if self.yuv is not None:
            return self.yuv.shape[0] * 2 // 3, self.yuv.shape[1]
        return self._image.shape[:2]

    @property
    def luma(self) -> np.ndarray:
        """A grey (H, W) uint8 view of the picture: the Y plane when decoded as
        planes (no conversion), else the BGR image converted to grey."""
        if self.yuv is not None:
            return self.yuv[: self.yuv.shape[0] * 2 // 3]
        return cv2.cvtColor(self._image, cv2.COLOR_BGR2GRAY)

    def __repr__(self) -> str:
        h, w = self.shape
        kind = "yuv420p" if self.yuv is not None else "bgr24"
        return f"Frame(index={self.index}, pts={self.pts}, time={self.time}, {w}x{h} {kind})"


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`steadyframe.io.probe` learns about a source.

    Attributes
    ----------
    path : str
        The source as given (file path, folder, camera index as text, URL).
    width, height : int
        Frame size as displayed, i.e. after the display rotation is applied.
    fps : float
        Average frame rate (30.0 when the source does not say).
    frame_count : int or None
        Frames declared by the container header, or, when the header has no
        count (Matroska, some AVI), the number of video packets found by
        demuxing the file once without decoding (files up to 512 MiB); images
        in a folder.  None when unknown (live sources, bigger such files).
    time_base : fractions.Fraction or None
        Unit of ``Frame.pts``; None when frames carry no timestamps.
    rotation : int
        Counter-clockwise degrees (0, 90, 180 or 270) by which decoded frames
        were rotated to be upright (FFmpeg's convention: a phone clip flagged
        ``-90`` reports 270); 0 when no display-rotation flag is present.
    has_audio : bool
        Whether the source has at least one audio stream.
    is_live : bool
        Camera or network stream: unknown length, cannot be re-read.
    codec : str
        Name of the video codec ("h264", "hevc", "ffv1", "png" ...), "" when
        the backend does not say.
    duration : float or None
        Seconds, when the container states it.
    rereadable : bool
        Whether opening the source again reads the same frames without a
        new network connection or a writer on the other end of a pipe:
        true for regular files and image folders only.  A run that needs
        two passes over a source that is not rereadable must make do with
        one (or refuse).
    """

    path: str
    width: int
    height: int
    fps: float
    frame_count: int | None
    time_base: Fraction | None
    rotation: int
    has_audio: bool
    is_live: bool
    codec: str = ""
    duration: float | None = None
    rereadable: bool = False


def normalize_rotation(degrees: float | int | None) -> int:
    """Snap a display-matrix angle to 0, 90, 180 or 270 (counter-clockwise).

    Parameters
    ----------
    degrees : float, int or None
        Counter-clockwise angle as returned by PyAV's ``VideoFrame.rotation``
        (FFmpeg's ``av_display_rotation_get``), any sign; None means 0.

    Returns
    -------
    int
        The nearest multiple of 90 in ``[0, 360)``.  Non-right angles (never
        seen in practice) are rounded to the nearest right angle.
    """
    if not degrees:
        return 0
    return int(round(float(degrees) / 90.0)) % 4 * 90


_ROT_CODES = {
    90: cv2.ROTATE_90_COUNTERCLOCKWISE,
    180: cv2.ROTATE_180,
    270: cv2.ROTATE_90_CLOCKWISE,
}


def rotate_upright(image: np.ndarray, rotation: int) -> np.ndarray:
    """Rotate a coded frame the way a player displays it.

    Parameters
    ----------
    image : ndarray
        Decoded (coded-orientation) image.
    rotation : int
        Counter-clockwise degrees from :func:`normalize_rotation`.  A file whose
        display matrix says ``-90`` (phones held upright) gives ``270`` here and
        the frame is turned 90 degrees clockwise, as ``ffplay`` does.

    Returns
    -------
    ndarray
        A C-contiguous image (the input itself when ``rotation`` is 0 and it is
        already contiguous).
    """
    code = _ROT_CODES.get(rotation)
    if code is None:
        return np.ascontiguousarray(image)
    return cv2.rotate(image, code)
