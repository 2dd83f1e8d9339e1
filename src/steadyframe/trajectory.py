"""Camera trajectory: accumulation, parameterisation and corrections.

Conventions (see :mod:`steadyframe.types`): ``motions[i]`` maps frame ``i`` to
frame ``i + 1``; the trajectory ``C[i]`` maps frame 0 to frame ``i``; the
correction ``W[i] = S[i] @ inv(C[i])`` maps input frame ``i`` to output frame
``i``, where ``S[i]`` is the smoothed trajectory.

A trajectory is smoothed as an ``(N, 10)`` parameter path, computed about the
frame centre so that rotation and zoom do not leak into translation:

====  ===========================================================
col   meaning
====  ===========================================================
0, 1  translation of the centre, tx, ty (pixels)
2     rotation angle (radians, unwrapped over time)
3     log of the isotropic scale
4-9   residual non-similarity part ``R = Sim^-1 @ C`` (affine and
      projective terms: r00-1, r01, r10, r11-1, r20, r21); all zero
      for translation, rigid and similarity models
====  ===========================================================
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "accumulate",
    "to_params",
    "from_params",
    "corrections",
    "centre_matrix",
    "clamp_corrections",
    "N_PARAMS",
]

N_PARAMS = 10


def centre_matrix(size: tuple[int, int]) -> np.ndarray:
    """Translation taking the frame centre of a ``(width, height)`` frame to the origin."""
    w, h = size
    T = np.eye(3)
    T[0, 2] = -(w - 1) / 2.0
    T[1, 2] = -(h - 1) / 2.0
    return T


def accumulate(motions: np.ndarray) -> np.ndarray:
    """Trajectory ``C`` (N+1, 3, 3) from inter-frame ``motions`` (N, 3, 3).

    Examples
    --------
    >>> m = np.tile(np.eye(3), (2, 1, 1)); m[:, 0, 2] = 1.5
    >>> accumulate(m)[:, 0, 2].tolist()
    [0.0, 1.5, 3.0]
    """
    motions = np.asarray(motions, dtype=np.float64).reshape(-1, 3, 3)
    C = np.empty((len(motions) + 1, 3, 3))
    C[0] = np.eye(3)
    for i, m in enumerate(motions):
        c = m @ C[i]
        C[i + 1] = c / c[2, 2] if abs(c[2, 2]) > 1e-12 else c
    return C


def to_params(C: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Parameter path (N, 10) of trajectory matrices ``C`` (N, 3, 3), see module doc."""
    C = np.asarray(C, dtype=np.float64).reshape(-1, 3, 3)
    T = centre_matrix(size)
    Cc = T @ C @ np.linalg.inv(T)
    Cc = Cc / Cc[:, 2:3, 2:3]
    a = 0.5 * (Cc[:, 0, 0] + Cc[:, 1, 1])
    b = 0.5 * (Cc[:, 1, 0] - Cc[:, 0, 1])
    s = np.hypot(a, b)
    s = np.where(s > 1e-9, s, 1.0)
    theta = np.unwrap(np.arctan2(b, a))
    P = np.zeros((len(C), N_PARAMS))
    P[:, 0] = Cc[:, 0, 2]
    P[:, 1] = Cc[:, 1, 2]
    P[:, 2] = theta
    P[:, 3] = np.log(s)
    sim = _similarity(P[:, 0], P[:, 1], theta, s)
    R = np.linalg.solve(sim, Cc)
    P[:, 4] = R[:, 0, 0] - 1.0
    P[:, 5] = R[:, 0, 1]
    P[:, 6] = R[:, 1, 0]
    P[:, 7] = R[:, 1, 1] - 1.0
    P[:, 8] = R[:, 2, 0]
    P[:, 9] = R[:, 2, 1]
    # numerical noise of similarity-only paths is not a real residual
    P[:, 4:][np.abs(P[:, 4:]) < 1e-12] = 0.0
    return P


def _similarity(tx, ty, theta, s) -> np.ndarray:
    n = np.size(tx)
    M = np.zeros((n, 3, 3))
    c, sn = s * np.cos(theta), s * np.sin(theta)
    M[:, 0, 0] = c
    M[:, 0, 1] = -sn
    M[:, 1, 0] = sn
    M[:, 1, 1] = c
    M[:, 0, 2] = tx
    M[:, 1, 2] = ty
    M[:, 2, 2] = 1.0
    return M


def from_params(P: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Trajectory matrices (N, 3, 3) from a parameter path (N, 10); inverse of :func:`to_params`."""
    P = np.atleast_2d(np.asarray(P, dtype=np.float64))
    sim = _similarity(P[:, 0], P[:, 1], P[:, 2], np.exp(P[:, 3]))
    R = np.zeros((len(P), 3, 3))
    R[:, 0, 0] = 1.0 + P[:, 4]
    R[:, 0, 1] = P[:, 5]
    R[:, 1, 0] = P[:, 6]
    R[:, 1, 1] = 1.0 + P[:, 7]
    R[:, 2, 0] = P[:, 8]
    R[:, 2, 1] = P[:, 9]
    R[:, 2, 2] = 1.0
    T = centre_matrix(size)
    return np.linalg.inv(T) @ (sim @ R) @ T


def corrections(C: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Per-frame corrections ``W = S @ inv(C)`` mapping input to output pixels."""
    W = np.asarray(S) @ np.linalg.inv(np.asarray(C))
    return W / W[:, 2:3, 2:3]


def clamp_corrections(W: np.ndarray, size: tuple[int, int], *, max_shift: float = 0.25,
                      max_angle_deg: float = 15.0, max_zoom: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """Corrections no larger than a stabilizer should ever apply, and which were clamped.

    A correction whose centre shift exceeds ``max_shift`` x the frame diagonal,
    whose rotation exceeds ``max_angle_deg`` or whose zoom leaves
    ``[1/max_zoom, max_zoom]`` means the trajectory estimate has gone wrong (a
    long featureless stretch, a cut); it is scaled back towards identity, all
    parameters by the same factor, so the output degrades to "less stabilized"
    rather than "mostly border".
    """
    W = np.asarray(W, dtype=np.float64).reshape(-1, 3, 3)
    P = to_params(W, size)
    diag = float(np.hypot(*size))
    over = np.stack([
        np.hypot(P[:, 0], P[:, 1]) / (max_shift * diag),
        np.abs(P[:, 2]) / np.deg2rad(max_angle_deg),
        np.abs(P[:, 3]) / np.log(max_zoom),
    ], axis=1).max(axis=1)
    clamped = over > 1.0
    if not clamped.any():
        return W, clamped
    P[clamped] /= over[clamped, None]
    out = W.copy()
    out[clamped] = from_params(P[clamped], size)
    return out, clamped
