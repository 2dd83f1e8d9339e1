"""steadyframe: video stabilization for shaky robot, drone and handheld footage."""

from .types import (
    Correspondences,
    Features,
    FitStatus,
    FrameReport,
    InputError,
    MotionFit,
    OptionError,
    OutputError,
    SteadyframeError,
)

__version__ = "0.1.0"

__all__ = [
    "Correspondences",
    "Features",
    "FitStatus",
    "FrameReport",
    "InputError",
    "MotionFit",
    "OptionError",
    "OutputError",
    "SteadyframeError",
    "__version__",
]
