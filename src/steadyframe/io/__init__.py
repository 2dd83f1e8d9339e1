"""Video input and output.

Reading: :func:`open_source` (files FFmpeg reads, image folders, cameras, URLs)
yields upright BGR :class:`Frame` objects; :func:`probe` describes a source.
Writing: :class:`VideoSink` encodes atomically (temporary file, then rename),
keeping timestamps and optionally the input's audio; :func:`check_outputs`
checks every output path of a run before any work starts; :func:`atomic_path`
writes any other file all at once or not at all.
"""

from ._atomic import atomic_path, new_file_mode
from ._frame import Frame, VideoInfo
from ._reader import VideoSource, open_source, probe, read_frames
from ._outputs import OUTPUT_KINDS, check_outputs
from ._writer import CODECS, VideoSink, check_output_path, ensure_folder, write_frames

__all__ = [
    "CODECS",
    "OUTPUT_KINDS",
    "Frame",
    "VideoInfo",
    "VideoSink",
    "VideoSource",
    "atomic_path",
    "check_output_path",
    "check_outputs",
    "ensure_folder",
    "new_file_mode",
    "open_source",
    "probe",
    "read_frames",
    "write_frames",
]
