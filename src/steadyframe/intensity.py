"""Motion-intensity classes from mean inter-frame displacement.

The three classes of the dual-channel ORB/SuperPoint stabilizer for mine-rescue
robots: static monitoring, mobile operation, impact interference.
"""

from __future__ import annotations

import numpy as np

from .types import InputError

__all__ = ["INTENSITY_BOUNDS", "motion_intensity", "intensity_segments",
           "motion_displacements"]

#: (low/medium, medium/high) bounds in pixels on the mean inter-frame
#: displacement: low < 1 px <= medium < 3 px <= high.
INTENSITY_BOUNDS = (1.0, 3.0)


def _magnitudes(displacements) -> np.ndarray:
    d = np.asarray(displacements, dtype=np.float64)
    if d.ndim == 0:
        d = d.reshape(1)
    elif d.ndim == 2 and d.shape[1] == 2:
        d = np.hypot(d[:, 0], d[:, 1])
    elif d.ndim != 1:
        raise InputError(f"displacements must be (N,) magnitudes or (N, 2) vectors, "
                         f"got shape {d.shape}")
    return d


def _classify(mean_px: float) -> str:
    lo, hi = INTENSITY_BOUNDS
    if mean_px < lo:
        return "low"
    if mean_px < hi:
        return "medium"
    return "high"


def _mean_finite(d: np.ndarray, what: str) -> float:
    ok = np.isfinite(d)
    if not ok.any():
        raise InputError(f"{what}: no finite displacement"
                         + (" (empty)" if d.size == 0 else ""))
    return float(np.abs(d[ok]).mean())


def motion_intensity(displacements) -> str:
    """Motion-intensity class of a clip from its mean inter-frame displacement.

    ``m = mean(|d_i|)`` over the finite entries (NaN / inf, e.g. failed motion
    estimates, are skipped); the class is ``"low"`` if ``m < 1``, ``"medium"``
    if ``1 <= m < 3`` and ``"high"`` if ``m >= 3`` (pixels,
    :data:`INTENSITY_BOUNDS`; the classes stand for static monitoring, mobile
    operation and impact interference).

    Parameters
    ----------
    displacements : float, (N,) or (N, 2) array-like
        Per-frame-pair displacement in pixels: magnitudes, or (dx, dy) vectors
        whose Euclidean norms are used. See :func:`motion_displacements`.

    Returns
    -------
    str
        One of ``"low"``, ``"medium"``, ``"high"``.

    Raises
    ------
    InputError
        No finite displacement, or a badly shaped input.
    """
    return _classify(_mean_finite(_magnitudes(displacements), "motion_intensity"))


def intensity_segments(displacements, segment: int = 30) -> list[str]:
    """Motion-intensity class of each consecutive block of ``segment`` displacements.

    Block ``k`` covers displacements ``[k * segment, min((k + 1) * segment, N))``
    (the last block may be shorter) and is classified by
    :func:`motion_intensity`.

    Parameters
    ----------
    displacements : (N,) or (N, 2) array-like
        Per-frame-pair displacement in pixels (N >= 1).
    segment : int
        Block length in frame pairs (default 30, about one second).

    Returns
    -------
    list of str
        ``ceil(N / segment)`` classes, each ``"low"``, ``"medium"`` or ``"high"``.

    Raises
    ------
    InputError
        Empty input, ``segment < 1``, or a block without finite displacement.
    """
    if int(segment) != segment or segment < 1:
        raise InputError(f"segment must be a positive integer, got {segment}")
    segment = int(segment)
    d = _magnitudes(displacements)
    if d.size == 0:
        raise InputError("intensity_segments: no displacements")
    return [_classify(_mean_finite(d[k:k + segment], f"segment starting at {k}"))
            for k in range(0, d.size, segment)]


def motion_displacements(motions, shape, grid: int = 3) -> np.ndarray:
    """Mean displacement, in pixels, that each inter-frame motion gives frame points.

    For motion ``M`` (3x3, mapping frame ``i`` points to frame ``i + 1``, see
    :mod:`steadyframe.types`) the displacement is the mean over a ``grid`` x
    ``grid`` lattice of points spanning the frame (corners, edge midpoints and
    centre for ``grid=3``) of ``|M p - p|``. A pure translation ``(tx, ty)``
    gives ``hypot(tx, ty)``. Feed the result to :func:`motion_intensity`.

    Parameters
    ----------
    motions : (N, 3, 3) array-like
        Inter-frame motions.
    shape : tuple
        Frame shape ``(height, width, ...)``.
    grid : int
        Points per side of the lattice (>= 2).

    Returns
    -------
    (N,) float64
        Mean displacement per motion, pixels.
    """
    ms = np.asarray(motions, dtype=np.float64).reshape(-1, 3, 3)
    h, w = int(shape[0]), int(shape[1])
    g = max(int(grid), 2)
    xs, ys = np.meshgrid(np.linspace(0, w - 1, g), np.linspace(0, h - 1, g))
    p = np.stack([xs.ravel(), ys.ravel(), np.ones(g * g)])  # (3, g*g)
    q = ms @ p  # (N, 3, g*g)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = q[:, :2] / q[:, 2:3]
    return np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]).mean(axis=1)
