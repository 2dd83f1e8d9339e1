"""Values passed between the pipeline's stages.

Coordinate conventions, stated once:

* Points are ``(N, 2)`` float32 arrays in **x-y order** (column, row), pixel
  centres at integer coordinates.
* A motion matrix is a 3x3 float64 homogeneous matrix acting on column vectors
  ``[x, y, 1]``.  ``motions[i]`` maps points of frame ``i`` to the same scene
  points in frame ``i + 1``.
* The trajectory ``C[i]`` maps frame 0 to frame ``i`` (``C[0]`` is identity,
  ``C[i+1] = motions[i] @ C[i]``).
* A correction ``W[i]`` maps pixels of input frame ``i`` to output frame ``i``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

__all__ = [
    "SteadyframeError",
    "InputError",
    "OptionError",
    "OutputError",
    "Features",
    "Correspondences",
    "MotionFit",
    "FitStatus",
    "FrameReport",
]


class SteadyframeError(Exception):
    """Base class of every error steadyframe raises on purpose.

    The message is one line meant for the user; the command line prints it as
    ``steadyframe: error: <message>`` and exits non-zero.
    """


class InputError(SteadyframeError):
    """The input cannot be read: missing, not a video, no frames, corrupt."""


class OptionError(SteadyframeError, ValueError):
    """An option value is unknown or out of range."""


class OutputError(SteadyframeError):
    """The output cannot be written (unwritable path, same as input ...)."""


def _as_points(a) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float32)
    if arr.size == 0:
        return np.zeros((0, 2), np.float32)
    return arr.reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class Features:
    """Keypoints and descriptors of one analysis frame.

    Attributes
    ----------
    xy : (N, 2) float32
        Keypoint positions, x-y order, analysis-frame pixels.
    scores : (N,) float32
        Detector response (higher is stronger).
    descriptors : (N, D) array or None
        uint8 for binary descriptors (Hamming), float32 for float ones (L2).
    binary : bool
        Whether ``descriptors`` are binary strings compared by Hamming distance.
    """

    xy: np.ndarray
    scores: np.ndarray
    descriptors: np.ndarray | None = None
    binary: bool = False

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @classmethod
    def empty(cls, dim: int = 32, binary: bool = True) -> "Features":
        """Zero keypoints, shapes kept."""
        dtype = np.uint8 if binary else np.float32
        return cls(np.zeros((0, 2), np.float32), np.zeros(0, np.float32),
                   np.zeros((0, dim), dtype), binary)


@dataclass(frozen=True, eq=False)
class Correspondences:
    """Point pairs between the previous analysis frame and the current one.

    Attributes
    ----------
    src : (N, 2) float32
        Points in the previous frame (x-y).
    dst : (N, 2) float32
        The same scene points in the current frame.
    n_keypoints : int
        Keypoints (or tracked corners) found in the current frame.
    distance : (N,) float32
        Match distance (descriptor distance, or forward-backward error for
        tracks); lower is better.
    fallback : str
        Why these pairs came from a fallback path (e.g. the FLANN matcher
        failed and brute force matched instead); empty when none was taken.
    """

    src: np.ndarray
    dst: np.ndarray
    n_keypoints: int = 0
    distance: np.ndarray | None = None
    fallback: str = ""

    def __post_init__(self):
        object.__setattr__(self, "src", _as_points(self.src))
        object.__setattr__(self, "dst", _as_points(self.dst))
        if self.src.shape != self.dst.shape:
            raise ValueError(f"src {self.src.shape} and dst {self.dst.shape} differ")
        if self.distance is None:
            object.__setattr__(self, "distance", np.zeros(len(self.src), np.float32))

    def __len__(self) -> int:
        return int(self.src.shape[0])

    @classmethod
    def empty(cls, n_keypoints: int = 0) -> "Correspondences":
        return cls(np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32), n_keypoints)

    def scaled(self, factor: float) -> "Correspondences":
        """Same pairs with coordinates multiplied by ``factor`` about pixel centres.

        Converts analysis-frame coordinates to full-frame ones when ``factor`` is
        the inverse of the analysis scale.
        """
        f = np.float32(factor)
        off = np.float32(0.5 * (factor - 1.0))
        return Correspondences(self.src * f + off, self.dst * f + off,
                               self.n_keypoints, self.distance, self.fallback)


class FitStatus(str, Enum):
    """How a frame's motion was obtained (recorded in the transforms log)."""

    OK = "ok"                  # features + robust fit succeeded
    DIRECT = "direct"          # features failed; direct alignment (ECC / phase correlation)
    PREDICTED = "predicted"    # everything failed; motion predicted from recent frames
    IDENTITY = "identity"      # nothing to predict from; no motion assumed
    FIRST = "first"            # frame 0: no previous frame


@dataclass(frozen=True, eq=False)
class MotionFit:
    """Result of fitting a motion model to correspondences.

    Falsy when the fit failed; ``reason`` then says why in a short phrase
    ("too few inliers: 7 < 12").

    Attributes
    ----------
    matrix : (3, 3) float64 or None
        Motion mapping ``src`` points onto ``dst`` points; None on failure.
    inliers : (N,) bool
        Which correspondences support the fit (all False on failure).
    reason : str
        Empty on success.
    rmse : float
        Root-mean-square reprojection error of the inliers, pixels (NaN on failure).
    moving : int
        Correspondences dropped by moving-object rejection before fitting
        (they follow another motion than the background); 0 when it is off.
    """

    matrix: np.ndarray | None
    inliers: np.ndarray
    reason: str = ""
    rmse: float = float("nan")
    moving: int = 0

    def __bool__(self) -> bool:
        return self.matrix is not None

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))

    @classmethod
    def failed(cls, reason: str, n: int = 0) -> "MotionFit":
        return cls(None, np.zeros(n, bool), reason)


@dataclass
class FrameReport:
    """Diagnostics of one frame, as written to the transforms log."""

    index: int
    time: float | None = None
    n_keypoints: int = 0
    n_matches: int = 0
    n_inliers: int = 0
    rmse: float = float("nan")
    status: FitStatus = FitStatus.OK
    reason: str = ""
    motion: np.ndarray = field(default_factory=lambda: np.eye(3))
    timings_ms: dict = field(default_factory=dict)
    #: Channel whose correspondences (or direct alignment) gave this frame's
    #: motion: ``klt``, ``orb`` ... or ``direct`` (empty when unknown).
    channel: str = ""

    @property
    def fell_back(self) -> bool:
        return self.status in (FitStatus.DIRECT, FitStatus.PREDICTED, FitStatus.IDENTITY)
