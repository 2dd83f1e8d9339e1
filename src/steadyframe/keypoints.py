"""Keypoint selection: keep a good, evenly spread subset of detections.

Pure NumPy (plus SciPy's KD-tree for :func:`anms`).  Points are ``(N, 2)``
arrays in **x-y order**; ``image_size`` is ``(width, height)``; scores are
"higher is stronger".  Every selector returns *indices* into its input, best
first, so callers can subset keypoints, descriptors and scores alike.

These implement the keypoint refinements of seed 000 (improved ORB /
SuperPoint detector branch): border keypoint removal, Top-K by score, and an
adaptive non-maximal suppression that spreads keypoints over the image, plus a
grid spread that does the same cell by cell.

>>> rng = np.random.default_rng(0)
>>> xy = rng.uniform(0, 100, (500, 2)).astype(np.float32)
>>> scores = rng.random(500).astype(np.float32)
>>> keep = remove_border(xy, (100, 100), 10)
>>> int(keep.sum()), bool(np.all((xy[keep] >= 10) & (xy[keep] <= 89)))
(326, True)
>>> idx = top_k(scores, 5)
>>> bool(np.all(np.diff(scores[idx]) <= 0)), len(idx)
(True, 5)
"""

from __future__ import annotations

import numpy as np

__all__ = ["spread_grid", "anms", "remove_border", "top_k", "cell_index"]

_EMPTY = np.zeros(0, np.intp)


def _prep(xy, scores=None):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if scores is None:
        return xy, None
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape[0] != xy.shape[0]:
        raise ValueError(f"{xy.shape[0]} points but {s.shape[0]} scores")
    return xy, s


def _clip_k(k, n: int) -> int:
    if k is None:
        return n
    return int(min(max(int(k), 0), n))


def top_k(scores, k: int | None) -> np.ndarray:
    """Indices of the ``k`` highest scores, best first (ties: lower index first).

    ``k=None`` or ``k >= len(scores)`` keeps all (sorted); ``k <= 0`` keeps none.

    >>> top_k(np.array([0.1, 0.9, 0.5, 0.9]), 3).tolist()
    [1, 3, 2]
    >>> top_k(np.array([]), 3).tolist()
    []
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    k = _clip_k(k, s.shape[0])
    if k == 0:
        return _EMPTY.copy()
    order = np.argsort(-s, kind="stable")
    return order[:k].astype(np.intp)


def remove_border(xy, image_size, b: float) -> np.ndarray:
    """Boolean mask of the points at least ``b`` pixels inside the image.

    Pixel centres are at integer coordinates, so a point is kept when
    ``b <= x <= W - 1 - b`` and ``b <= y <= H - 1 - b`` (``image_size = (W, H)``).
    Non-finite points are dropped.

    >>> remove_border(np.array([[0, 5], [5, 5], [9, 5], [5, 7]]), (10, 8), 1).tolist()
    [False, True, False, False]
    """
    xy, _ = _prep(xy)
    w, h = float(image_size[0]), float(image_size[1])
    x, y = xy[:, 0], xy[:, 1]
    with np.errstate(invalid="ignore"):
        return (x >= b) & (x <= w - 1 - b) & (y >= b) & (y <= h - 1 - b)


def cell_index(xy, image_size, grid) -> np.ndarray:
    """Cell number (row-major, ``row * cols + col``) of each point in a ``(cols, rows)`` grid."""
    xy, _ = _prep(xy)
    cols, rows = int(grid[0]), int(grid[1])
    if cols < 1 or rows < 1:
        raise ValueError(f"grid must be two positive ints, got {grid}")
    w, h = float(image_size[0]), float(image_size[1])
    # Image extent is [-0.5, W - 0.5] with pixel centres at integers.
    cx = np.floor((xy[:, 0] + 0.5) * (cols / max(w, 1e-9))).astype(np.int64)
    cy = np.floor((xy[:, 1] + 0.5) * (rows / max(h, 1e-9))).astype(np.int64)
    cx = np.clip(cx, 0, cols - 1)
    cy = np.clip(cy, 0, rows - 1)
    return cy * cols + cx


def spread_grid(xy, scores, image_size, grid=(8, 6), k: int | None = None) -> np.ndarray:
    """Indices of up to ``k`` points spread evenly over a ``(cols, rows)`` grid.

    Points are ranked within their cell by score; every cell gives its best
    point before any cell gives its second, and so on (round robin, strongest
    first within a round).  A cell with few points leaves its share to the
    others, so ``k`` points are returned whenever there are that many, but one
    heavily textured region cannot take them all.

    >>> rng = np.random.default_rng(1)
    >>> # 400 strong points crowd the top-left corner, 40 weak ones elsewhere
    >>> xy = np.vstack([rng.uniform(0, 20, (400, 2)), rng.uniform(0, 100, (40, 2))])
    >>> s = np.r_[rng.uniform(1, 2, 400), rng.uniform(0, 1, 40)]
    >>> cells = lambda i: len(np.unique(cell_index(xy[i], (100, 100), (4, 4))))
    >>> cells(top_k(s, 40)), cells(spread_grid(xy, s, (100, 100), (4, 4), 40))
    (1, 16)
    """
    xy, s = _prep(xy, scores)
    n = xy.shape[0]
    k = _clip_k(k, n)
    if k == 0:
        return _EMPTY.copy()
    cell = cell_index(xy, image_size, grid)
    # Sort by (cell, -score, index) to rank points inside their cell.
    order = np.lexsort((np.arange(n), -s, cell))
    sc = cell[order]
    start = np.r_[0, np.flatnonzero(np.diff(sc)) + 1]
    counts = np.diff(np.r_[start, n])
    rank_sorted = np.arange(n) - np.repeat(start, counts)
    rank = np.empty(n, np.int64)
    rank[order] = rank_sorted
    final = np.lexsort((np.arange(n), -s, rank))
    return final[:k].astype(np.intp)


def anms(xy, scores, k: int | None, robust: float = 0.9) -> np.ndarray:
    """Adaptive non-maximal suppression (Brown, Szeliski & Winder 2005).

    Each point's suppression radius is the distance to the nearest point that
    is sufficiently stronger (``score_i < robust * score_j``); a point that
    no point is sufficiently stronger than uses the nearest strictly stronger
    point instead, and the strongest point has an infinite radius.  The ``k`` points with the largest
    radii are kept (ties: stronger first), which spreads strong keypoints
    evenly: a weak point survives if nothing much stronger is near it.

    Scores should be positive for ``robust`` to mean a relative margin.
    Exact; a KD-tree finds most radii among a few nearest neighbours and only
    the local maxima are compared against all stronger points.

    >>> rng = np.random.default_rng(2)
    >>> # 300 strong points crowd the top-left corner, 60 weaker ones elsewhere
    >>> xy = np.vstack([rng.uniform(0, 25, (300, 2)), rng.uniform(0, 100, (60, 2))])
    >>> s = np.r_[rng.uniform(1, 2, 300), rng.uniform(0.1, 1, 60)]
    >>> idx = anms(xy, s, 30)
    >>> int(idx[0]) == int(np.argmax(s)), len(idx)
    (True, 30)
    >>> cells = lambda i: len(np.unique(cell_index(xy[i], (100, 100), (4, 4))))
    >>> cells(top_k(s, 30)), cells(idx)
    (1, 15)
    """
    xy, s = _prep(xy, scores)
    n = xy.shape[0]
    k = _clip_k(k, n)
    if k == 0:
        return _EMPTY.copy()
    if n == 1:
        return np.zeros(1, np.intp)
    radius = _suppression_radius(xy, s, float(robust))
    final = np.lexsort((np.arange(n), -s, -radius))
    return final[:k].astype(np.intp)


def _suppression_radius(xy: np.ndarray, s: np.ndarray, robust: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    n = xy.shape[0]
    radius = np.full(n, np.inf)
    nn = min(n, 32)
    dist, idx = cKDTree(xy).query(xy, k=nn)
    dist = dist.reshape(n, nn)
    idx = idx.reshape(n, nn)
    stronger = s[:, None] < robust * s[idx]  # neighbours come sorted by distance
    found = stronger.any(axis=1)
    first = np.argmax(stronger, axis=1)
    radius[found] = dist[found, first[found]]
    # Points with no robustly stronger point among their neighbours: brute
    # force against the stronger points only (a prefix of the points sorted by
    # score), in chunks to bound memory.  A point that no point is robustly
    # stronger than (within 1/robust of the maximum) falls back to the nearest
    # strictly stronger point, so that near-equal strong points crowded
    # together do not all get an infinite radius; only the strongest point
    # keeps ``inf``.
    order = np.lexsort((np.arange(n), -s))       # strongest first, ties by index
    pos = np.empty(n, np.int64)
    pos[order] = np.arange(n)
    rest = np.flatnonzero(~found)
    rest = rest[np.argsort(pos[rest], kind="stable")]
    xs, ss = xy[order], s[order]
    chunk = 128
    for c in range(0, rest.size, chunk):
        ii = rest[c:c + chunk]
        pi = pos[ii]
        m = int(pi.max())                      # candidates: sorted positions < m
        if m == 0:
            continue
        d2 = ((xy[ii, None, :] - xs[None, :m, :]) ** 2).sum(-1)
        r_rob = np.where(s[ii, None] < robust * ss[None, :m], d2, np.inf).min(axis=1)
        r_any = np.where(np.arange(m)[None, :] < pi[:, None], d2, np.inf).min(axis=1)
        radius[ii] = np.sqrt(np.where(np.isfinite(r_rob), r_rob, r_any))
    return radius
