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

_LAZY = {"stabilize": "api", "Stabilizer": "api", "RunResult": "api", "build_config": "config",
         "Config": "config", "PRESETS": "config"}


def __getattr__(name: str):
    """``steadyframe.stabilize`` and friends, imported on first use (OpenCV is heavy)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'steadyframe' has no attribute {name!r}")

__all__ = [
    "stabilize",
    "Stabilizer",
    "RunResult",
    "build_config",
    "Config",
    "PRESETS",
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
