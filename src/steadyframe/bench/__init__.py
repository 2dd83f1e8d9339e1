"""Benchmarking: synthetic shaky clips with exact ground truth, and the residual-jitter measure."""

from .jitter import JitterResult, path_jitter, residual_jitter, residual_jitter_files
from .photos import PHOTOS, load_photo
from .synth import (
    INTENSITIES,
    INTENSITY_TARGETS,
    JITTERS,
    PATHS,
    SynthClip,
    SynthSpec,
    centre_displacement,
    synthesize,
    write_clip,
)

__all__ = [
    "PHOTOS",
    "load_photo",
    "PATHS",
    "JITTERS",
    "INTENSITIES",
    "INTENSITY_TARGETS",
    "SynthSpec",
    "SynthClip",
    "synthesize",
    "write_clip",
    "centre_displacement",
    "JitterResult",
    "residual_jitter",
    "residual_jitter_files",
    "path_jitter",
]
