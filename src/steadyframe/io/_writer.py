"""Writing: :class:`VideoSink`, :func:`check_output_path`, :func:`write_frames`."""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Iterable

import av
import cv2
import numpy as np

from ..types import InputError, OptionError, OutputError
from ._atomic import new_file_mode
from ._frame import Frame

__all__ = ["VideoSink", "check_output_path", "write_frames", "CODECS"]

_log = logging.getLogger("steadyframe")


#: Encoder threads (0: the encoder's choice; libx264 ``threads=auto``).  Fixed
#: counts measured no faster on two cores (docs/benchmarks.md, "Codec
#: threading"); the benchmarks set it to compare.
ENCODER_THREADS = 0


@dataclass(frozen=True)
class _Codec:
    encoder: str
    pix_fmt: str
    extensions: tuple[str, ...]


#: Codecs a :class:`VideoSink` can write, with the FFmpeg encoder, default
#: pixel format and the file extensions (containers) allowed for each.
CODECS: dict[str, _Codec] = {
    "h264": _Codec("libx264", "yuv420p", (".mp4", ".mov", ".mkv", ".m4v")),
    "hevc": _Codec("libx265", "yuv420p", (".mp4", ".mov", ".mkv")),
    "ffv1": _Codec("ffv1", "bgr0", (".mkv", ".avi")),
    "mjpeg": _Codec("mjpeg", "yuvj420p", (".avi", ".mkv", ".mov")),
}
_ALIASES = {
    "avc": "h264", "x264": "h264", "libx264": "h264",
    "h265": "hevc", "x265": "hevc", "libx265": "hevc",
    "mjpg": "mjpeg", "jpeg": "mjpeg",
}
_FORMATS = {".mp4": "mp4", ".m4v": "mp4", ".mov": "mov", ".mkv": "matroska", ".avi": "avi"}
# Audio codecs stream-copied as they are into each container; others become AAC.
_AUDIO_COPY = {
    "mp4": {"aac", "mp3", "ac3", "eac3", "alac", "flac", "opus"},
    "mov": {"aac", "mp3", "ac3", "eac3", "alac", "pcm_s16le", "pcm_s24le", "pcm_f32le"},
    "matroska": None,  # anything the muxer accepts
    "avi": {"mp3", "mp2", "ac3", "aac", "pcm_s16le", "pcm_u8"},
}


def _codec_key(codec: str) -> str:
    key = _ALIASES.get(str(codec).lower(), str(codec).lower())
    if key not in CODECS:
        raise OptionError(f"unknown codec {codec!r} (choose from {', '.join(CODECS)})")
    return key


def check_output_path(out, inp=None, *, codec: str = "h264") -> Path:
    """Check that a video can be written to ``out`` before any work is done.

    Parameters
    ----------
    out : str or os.PathLike
        Output file path.
    inp : str, os.PathLike or None
        The input; writing onto it is refused (same resolved path, or the
        same file through a link).  Camera indices and URLs are ignored.
    codec : str
        Codec the file will be written with; decides the allowed extensions
        (see ``CODECS``).

    Returns
    -------
    pathlib.Path
        ``out`` as an absolute path.

    Raises
    ------
    OutputError
        One line naming ``out``: same as the input, is a directory, its folder
        is missing / not a folder / not writable, or its extension does not fit
        ``codec``.
    OptionError
        ``codec`` is unknown.
    """
    spec = CODECS[_codec_key(codec)]
    p = Path(os.fspath(out)).expanduser()
    ap = Path(os.path.abspath(p))
    if inp is not None and isinstance(inp, (str, os.PathLike)) and "://" not in os.fspath(inp):
        ip = Path(os.fspath(inp)).expanduser()
        same = ap.resolve() == Path(os.path.abspath(ip)).resolve()
        if not same and p.exists() and ip.exists():
            try:
                same = os.path.samefile(p, ip)
            except OSError:
                same = False
        if same:
            raise OutputError(f"{out}: output is the same file as the input; choose another output path")
    from ._outputs import check_target  # _outputs imports this module's codec table

    check_target(out, "output video")
    ext = p.suffix.lower()
    if ext not in spec.extensions:
        shown = ext or "(none)"
        raise OutputError(
            f"{out}: extension {shown} does not fit codec {_codec_key(codec)} "
            f"(use {', '.join(spec.extensions)})"
        )
    return ap


def ensure_folder(path, what: str = "output folder", *, create: bool = True) -> Path:
    """``path`` as an existing writable folder (created if needed), or OutputError naming ``what``.

    With ``create=False`` nothing is created: it only checks that the folder
    exists and is writable, or could be created (no file in the way, the
    nearest existing parent is a writable folder), so that a run can check
    its outputs before any work and create the folder only when it writes
    into it (a failed run then leaves no empty folder behind).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"cannot write {what} {p}: it is a file, not a folder")
    if not create:
        if p.is_dir():
            if not os.access(p, os.W_OK | os.X_OK):
                raise OutputError(f"{what} {p} is not writable")
            return p
        parent = Path(os.path.abspath(p)).parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"cannot create {what} {p}: {parent} is a file, not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"cannot create {what} {p}: {parent} is not writable")
        return p
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {what} {p}: {e.strerror or e}") from None
    if not os.access(p, os.W_OK):
        raise OutputError(f"{what} {p} is not writable")
    return p


def _as_fraction(x, what: str) -> Fraction:
    try:
        f = x if isinstance(x, Fraction) else Fraction(x).limit_denominator(1_001_000)
    except (TypeError, ValueError, ZeroDivisionError):
        raise OptionError(f"{what} must be a positive number, got {x!r}") from None
    if f <= 0:
        raise OptionError(f"{what} must be a positive number, got {x!r}")
    return f


def _needs_even(pix_fmt: str) -> tuple[bool, bool]:
    """(even width needed, even height needed) for ``pix_fmt`` (chroma subsampling)."""
    fmt = av.VideoFormat(pix_fmt, 2, 2)
    return fmt.chroma_width(2) < 2, fmt.chroma_height(2) < 2


class VideoSink:
    """Encode frames into a video file, atomically.

    Frames go to a hidden temporary file next to ``path``; it replaces
    ``path`` (``os.replace``) only when the sink is closed without error.  If
    the ``with`` block raises, or :meth:`abort` is called, the temporary file
    is deleted and any file already at ``path`` is left untouched.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; its extension picks the container (see ``CODECS``:
        h264/hevc: .mp4 .mov .mkv (.m4v); ffv1: .mkv .avi; mjpeg: .avi .mkv .mov).
    width, height : int
        Size of the images passed to :meth:`write`.
    fps : float or Fraction
        Frame rate: the rate of the stream, and the spacing of frames written
        without ``pts``.  29.97 style floats are snapped to 30000/1001.
    time_base : Fraction, optional
        Unit of the ``pts`` given to :meth:`write`.  Default ``1/fps``.  Pass the
        source's ``time_base`` together with each ``Frame.pts`` to keep variable
        frame-rate timing: output timestamps equal input timestamps (to the
        container's precision; Matroska stores milliseconds).
    codec : {"h264", "hevc", "ffv1", "mjpeg"}
        h264 = libx264, hevc = libx265, ffv1 = lossless (BGR kept bit-exact,
        ``bgr0``), mjpeg = motion JPEG.
    crf : int
        Quality for h264/hevc (0-51, lower is better); for mjpeg it is mapped to
        the JPEG quantiser ``q = clip(1 + crf / 8, 2, 31)``; ignored by ffv1.
    preset : str
        libx264/libx265 speed preset.
    audio_from : str, os.PathLike or VideoSource, optional
        File whose first audio stream is put into the output: stream-copied
        when the container accepts the codec, else re-encoded to AAC.  Audio
        outside the written video's time span (first frame time - 0.1 s to the
        last frame's end) is dropped, so a trimmed video gets trimmed audio.
        Nothing happens if that file has no audio.  An opened source that can
        be read only once (pipe, device, URL) hands over its audio packets as
        its video is read (``VideoSource.audio_feed``), without being opened
        again; a path to such a source is not opened again either: its audio
        is left out (``audio`` stays None) and a warning is logged.
    pix_fmt : str, optional
        Override the encoder pixel format (e.g. "yuv444p" for h264).

    Notes
    -----
    With a chroma-subsampled pixel format (yuv420p, the h264/hevc/mjpeg
    default) an odd width or height is padded to the next even number by
    repeating the last column/row; ``encoded_width``/``encoded_height`` give
    the size actually stored (at most 1 pixel larger).  ffv1 (``bgr0``) stores
    any size as is.

    Attributes
    ----------
    path : pathlib.Path
    encoded_width, encoded_height : int
    frames_written : int
    audio : {"copy", "aac", None}
        How audio went in (None: no audio).
    """

    def __init__(self, path, *, width: int, height: int, fps, time_base=None, codec: str = "h264",
                 crf: int = 20, preset: str = "veryfast", audio_from=None, pix_fmt: str | None = None):
        self._tmp: str | None = None
        self._container = None
        self._audio_in = None
        self._audio_feed = None
        self._done = False
        key = _codec_key(codec)
        spec = CODECS[key]
        self.codec = key
        if int(width) != width or int(height) != height or width <= 0 or height <= 0:
            raise OptionError(f"width and height must be positive integers, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self._fps = _as_fraction(fps, "fps")
        self.fps = float(self._fps)
        self.time_base = _as_fraction(time_base, "time_base") if time_base is not None else 1 / self._fps
        self._step = max(1, int(round(1 / (self._fps * self.time_base))))
        self.path = check_output_path(path, codec=key)
        self.pix_fmt = pix_fmt or spec.pix_fmt
        try:
            even_w, even_h = _needs_even(self.pix_fmt)
        except (ValueError, av.FFmpegError):
            raise OptionError(f"unknown pixel format {self.pix_fmt!r}") from None
        self.encoded_width = self.width + (self.width % 2 if even_w else 0)
        self.encoded_height = self.height + (self.height % 2 if even_h else 0)
        self.frames_written = 0
        self.audio: str | None = None
        self._last_pts: int | None = None
        self._first_time: float | None = None
        self._end_time = 0.0
        self._pending_audio = None

        ext = self.path.suffix.lower()
        fmt = _FORMATS[ext]
        try:
            fd, self._tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.",
                                             suffix=f".part{ext}")
            os.close(fd)
            self._container = av.open(self._tmp, mode="w", format=fmt)
            self._open_video(spec, key, crf, preset, fmt)
            if audio_from is not None:
                self._open_audio(audio_from, fmt)
        except BaseException as e:
            self.abort()
            if isinstance(e, (OptionError, OutputError, InputError)):
                raise
            if isinstance(e, av.FFmpegError):
                raise OutputError(f"{path}: cannot set up {key} encoder: {' '.join(str(e).split())}") from None
            if isinstance(e, OSError):
                raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
            raise

    # ----------------------------------------------------------------- setup
    def _open_video(self, spec: _Codec, key: str, crf, preset, fmt: str) -> None:
        opts: dict[str, str] = {}
        if key in ("h264", "hevc"):
            if not 0 <= crf <= 51:
                raise OptionError(f"crf must be within 0..51, got {crf}")
            opts["crf"] = str(crf)
            opts["preset"] = str(preset)
            if key == "hevc":
                opts["x265-params"] = "log-level=error"
        elif key == "ffv1":
            # Version 3 with slices lets the encoder (and decoders) use threads.
            opts.update(level="3", slices="4", slicecrc="1", g="1")
        s = self._container.add_stream(spec.encoder, rate=self._fps, options=opts)
        s.width = self.encoded_width
        s.height = self.encoded_height
        s.pix_fmt = self.pix_fmt
        cc = s.codec_context
        cc.time_base = self.time_base
        s.time_base = self.time_base
        cc.thread_type = "AUTO"
        cc.thread_count = ENCODER_THREADS
        if key == "mjpeg":
            q = int(np.clip(round(1 + crf / 8), 2, 31))
            cc.qmin = cc.qmax = q
            cc.bit_rate = 0
        if key == "hevc" and fmt in ("mp4", "mov"):
            try:
                cc.codec_tag = "hvc1"  # plays in QuickTime/Safari
            except Exception:  # pragma: no cover - cosmetic
                pass
        self._stream = s

    def _open_audio(self, audio_from, fmt: str) -> None:
        if hasattr(audio_from, "audio_feed"):  # an opened VideoSource
            if getattr(audio_from, "rereadable", False):
                audio_from = audio_from.path
            else:
                self._audio_feed = audio_from.audio_feed()
                if self._audio_feed is not None:
                    self._add_audio_stream(self._audio_feed.stream, fmt)
                return
        src = os.fspath(audio_from)
        if "://" in src or (os.path.exists(src) and not os.path.isfile(src)):
            _log.warning("audio of %s left out: it can be read only once (pass the opened source "
                         "as audio_from to keep it)", src)
            return
        if not os.path.exists(src):
            raise InputError(f"{src}: no such file (audio source)")
        try:
            self._audio_in = av.open(src, mode="r", metadata_errors="ignore")
        except av.FFmpegError as e:
            raise InputError(f"{src}: cannot read audio ({' '.join(str(e).split())})") from None
        if not self._audio_in.streams.audio:
            self._audio_in.close()
            self._audio_in = None
            return
        ia = self._audio_in.streams.audio[0]
        self._add_audio_stream(ia, fmt)
        self._audio_packets = self._audio_in.demux(ia)

    def _add_audio_stream(self, ia, fmt: str) -> None:
        name = ia.codec_context.name
        allowed = _AUDIO_COPY.get(fmt)
        if name in self._container.supported_codecs and (allowed is None or name in allowed):
            self._audio_out = self._container.add_stream_from_template(ia)
            self.audio = "copy"
        else:
            rate = ia.codec_context.sample_rate or 48000
            n_ch = ia.codec_context.layout.nb_channels or 2
            layout = {1: "mono", 2: "stereo"}.get(n_ch) or av.AudioLayout(n_ch).name
            self._audio_out = self._container.add_stream("aac", rate=rate, layout=layout)
            self.audio = "aac"
        self._audio_src = ia

    def _next_audio_packet(self):
        """The next source audio packet, or None (the end; for a feed: nothing more yet)."""
        if self._audio_feed is not None:
            return self._audio_feed.pop()
        try:
            return next(self._audio_packets)
        except (StopIteration, av.FFmpegError):
            self._audio_packets = iter(())
            return None

    # --------------------------------------------------------------- writing
    def write(self, image: np.ndarray, pts: int | None = None) -> None:
        """Encode one frame.

        Parameters
        ----------
        image : (height, width, 3) uint8 ndarray
            BGR image (a 2-D gray image is accepted too); any strides.
        pts : int, optional
            Timestamp in ``time_base`` units.  None: previous pts + ``1/fps``
            (0 for the first frame).  A pts not greater than the previous one is
            bumped to previous + 1 so that every frame is kept.

        Raises
        ------
        ValueError
            Wrong image shape or dtype, or the sink is closed.
        OutputError
            The encoder or muxer failed.
        """
        if self._done:
            raise ValueError(f"{self.path}: sink is closed")
        img = np.asarray(image)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) uint8 BGR image, got {img.shape} {img.dtype}")
        if img.shape[:2] != (self.height, self.width):
            raise ValueError(
                f"frame is {img.shape[1]}x{img.shape[0]} but {self.path.name} is {self.width}x{self.height}"
            )
        if (self.encoded_width, self.encoded_height) != (self.width, self.height):
            img = cv2.copyMakeBorder(img, 0, self.encoded_height - self.height, 0,
                                     self.encoded_width - self.width, cv2.BORDER_REPLICATE)
        img = np.ascontiguousarray(img)
        if self.pix_fmt == "yuv420p":
            # OpenCV's BT.601 conversion: 2-3x faster than swscale here, and it
            # releases the GIL so it overlaps with analysis in the other thread
            frame = av.VideoFrame.from_ndarray(cv2.cvtColor(img, cv2.COLOR_BGR2YUV_I420), format="yuv420p")
        else:
            frame = av.VideoFrame.from_ndarray(img, format="bgr24")
        self._encode(frame, pts)

    @property
    def takes_i420(self) -> bool:
        """Whether :meth:`write_i420` stores planes as given (no conversion)."""
        return self.pix_fmt == "yuv420p" and (self.encoded_width, self.encoded_height) == (self.width, self.height)

    def write_i420(self, yuv: np.ndarray, pts: int | None = None) -> None:
        """Encode one frame given as packed I420 planes ``(height * 3 // 2, width)``.

        Limited-range BT.601 planes, as :attr:`Frame.yuv <steadyframe.io.Frame>`
        holds them.  Stored as they are when :attr:`takes_i420`, else
        converted to BGR and written by :meth:`write`.  ``pts`` as for
        :meth:`write`.
        """
        if self._done:
            raise ValueError(f"{self.path}: sink is closed")
        yuv = np.asarray(yuv)
        if (yuv.dtype != np.uint8 or yuv.shape != (self.height * 3 // 2, self.width)
                or self.height % 2 or self.width % 2):
            raise ValueError(f"expected ({self.height * 3 // 2}, {self.width}) uint8 I420 planes, "
                             f"got {yuv.shape} {yuv.dtype}")
        if not self.takes_i420:
            self.write(cv2.cvtColor(yuv, cv2.COLOR_YUV2BGR_I420), pts)
            return
        self._encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(yuv), format="yuv420p"), pts)

    def _encode(self, frame, pts: int | None) -> None:
        if pts is None:
            pts = 0 if self._last_pts is None else self._last_pts + self._step
        else:
            pts = int(pts)
            if self._last_pts is not None and pts <= self._last_pts:
                pts = self._last_pts + 1
        frame.pts = pts
        frame.time_base = self.time_base
        t = float(pts * self.time_base)
        if self._first_time is None:
            self._first_time = t
        self._end_time = t + 1.0 / self.fps
        try:
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
            if self.audio is not None:
                self._pump_audio(t)
        except av.FFmpegError as e:
            raise OutputError(f"{self.path}: encoding failed at frame {self.frames_written}: "
                              f"{' '.join(str(e).split())}") from None
        self._last_pts = pts
        self.frames_written += 1

    def _pump_audio(self, until: float | None) -> None:
        """Mux source audio up to ``until`` seconds (everything left when None)."""
        ia, oa = self._audio_src, self._audio_out
        lo = (self._first_time or 0.0) - 0.1
        hi = self._end_time
        while True:
            pkt = self._pending_audio
            self._pending_audio = None
            if pkt is None:
                pkt = self._next_audio_packet()
                if pkt is None:
                    break
            if pkt.dts is None or pkt.pts is None:
                continue
            tb = pkt.time_base or ia.time_base
            start = float(pkt.pts * tb)
            if until is not None and start > until:
                self._pending_audio = pkt
                break
            end = start + float((pkt.duration or 0) * tb)
            if end < lo or start >= hi:
                if start >= hi and until is None:
                    break
                continue
            if self.audio == "copy":
                pkt.stream = oa
                self._container.mux(pkt)
            else:
                try:
                    frames = pkt.decode()
                except av.FFmpegError:
                    continue
                for fr in frames:
                    fr.pts = None
                    for p in oa.encode(fr):
                        self._container.mux(p)
        if until is None and self.audio == "aac":
            for p in oa.encode(None):
                self._container.mux(p)

    # -------------------------------------------------------------- finishing
    def close(self) -> None:
        """Flush the encoder, finish the file and move it onto ``path``.

        Idempotent.  On any failure the temporary file is removed, ``path`` is
        left as it was, and OutputError is raised.  Closing a sink that got no
        frame is an error too (an empty video is not a usable output).
        """
        if self._done:
            return
        try:
            if self.frames_written == 0:
                raise OutputError(f"{self.path}: no frames were written; output not created")
            try:
                for packet in self._stream.encode(None):
                    self._container.mux(packet)
                if self.audio is not None:
                    self._pump_audio(None)
                self._container.close()
            except av.FFmpegError as e:
                raise OutputError(f"{self.path}: finishing the file failed: {' '.join(str(e).split())}") from None
            self._container = None
            self._close_audio()
            self._set_mode(self._tmp)
            try:
                os.replace(self._tmp, self.path)
            except OSError as e:
                raise OutputError(f"cannot write {self.path}: {e.strerror or e}") from None
            self._tmp = None
            self._done = True
        except BaseException:
            self.abort()
            raise

    def _set_mode(self, tmp: str) -> None:
        # mkstemp makes 0600 files; give the result the mode a plain open() would.
        try:
            os.chmod(tmp, new_file_mode(self.path))
        except OSError:
            pass

    def _close_audio(self) -> None:
        if self._audio_in is not None:
            try:
                self._audio_in.close()
            finally:
                self._audio_in = None

    def abort(self) -> None:
        """Stop without producing output: delete the temporary file (idempotent)."""
        self._done = True
        if self._container is not None:
            try:
                self._container.close()
            except Exception:
                pass
            self._container = None
        try:
            self._close_audio()
        except Exception:
            pass
        if self._tmp is not None:
            try:
                os.unlink(self._tmp)
            except OSError:
                pass
            self._tmp = None

    def __enter__(self) -> "VideoSink":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
        else:
            self.close()

    def __del__(self):
        if not getattr(self, "_done", True):
            self.abort()


def write_frames(path, frames: Iterable, fps, **kw) -> int:
    """Write a sequence of images (or :class:`Frame` objects) to ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    frames : iterable of ndarray or Frame
        BGR images, all the same size.  For ``Frame`` objects their ``pts`` is
        written when ``time_base`` is passed in ``kw``.
    fps : float
        Frame rate.
    **kw
        Passed to :class:`VideoSink` (``codec``, ``crf``, ``time_base`` ...).

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    OutputError
        As :class:`VideoSink`; also when ``frames`` is empty.
    """
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise OutputError(f"{path}: no frames to write") from None
    use_pts = kw.get("time_base") is not None

    def unpack(f):
        if isinstance(f, Frame):
            return f.image, (f.pts if use_pts else None)
        return f, None

    img, pts = unpack(first)
    h, w = np.asarray(img).shape[:2]
    with VideoSink(path, width=w, height=h, fps=fps, **kw) as sink:
        sink.write(img, pts)
        for f in it:
            sink.write(*unpack(f))
        return sink.frames_written
