"""Solving a long clip as overlapping windows whose seams stay continuous."""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["solve_in_windows"]


def solve_in_windows(n: int, width: int, solve: Callable[[int, int, np.ndarray | None], np.ndarray], *,
                     window: int, overlap: int, seam: int) -> np.ndarray:
    """Rows (n, width) from ``solve(start, end, fixed)`` over windows of at most ``window`` frames.

    Each window after the first starts ``seam`` frames before the end of what
    the previous one committed, with those frames' rows passed as ``fixed``
    (the solver holds them), and the last ``overlap`` frames of every window
    but the last are solved again by the next.

    >>> calls = []
    >>> def solve(a, b, fixed):
    ...     calls.append((a, b, None if fixed is None else len(fixed)))
    ...     return np.arange(a, b, dtype=float)[:, None]
    >>> solve_in_windows(10, 1, solve, window=6, overlap=2, seam=1)[:, 0].tolist()
    [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
    >>> calls
    [(0, 6, None), (3, 9, 1), (6, 10, 1)]
    """
    out = np.zeros((n, width))
    start, fixed = 0, None
    while True:
        end = min(n, start + window)
        sol = solve(start, end, fixed)
        if end == n:
            out[start:] = sol
            return out
        keep = end - overlap
        out[start:keep] = sol[:keep - start]
        start = keep - seam
        fixed = out[start:keep]
