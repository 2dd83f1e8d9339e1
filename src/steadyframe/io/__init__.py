"""Video input and output.

Reading: :func:`open_source` (files FFmpeg reads, image folders, cameras, URLs)
yields upright BGR :class:`Frame` objects; :func:`probe` describes a source.
Writing: :class:`VideoSink` encodes atomically (temporary file, then rename),
keeping timestamps and optionally the input's audio.
"""

from ._frame import Frame, VideoInfo
from ._reader import VideoSource, open_source, probe, read_frames
from ._writer import CODECS, VideoSink, check_output_path, ensure_folder, write_frames

__all__ = [
    "CODECS",
    "Frame",
    "VideoInfo",
    "VideoSink",
    "VideoSource",
    "check_output_path",
    "ensure_folder",
    "open_source",
    "probe",
    "read_frames",
    "write_frames",
]
