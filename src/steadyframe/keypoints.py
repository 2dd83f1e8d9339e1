"""Keypoint selection: keep a good, evenly spread subset of detections.

Pure NumPy (plus SciPy's KD-tree for :func:`anms`).  Points are ``(N, 2)``
arrays in **x-y order**; ``image_size`` is ``(width, height)``; scores are
"higher is stronger".  Every selector returns *indices* into its input, best
first, so callers can subset keypoints, descriptors and scores alike.

These implement the keypoint refinements of the mine-rescue paper (improved ORB /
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

__all__ = ["spread_grid", "anms", "remove_border", "top_k", "cell_index", "nms_fixed", "nms_adaptive",
           "local_texture"]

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


# --------------------------------------------------------------------------- NMS (the mine-rescue paper §2.3 (3))


def _suppressed(xy: np.ndarray, s: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Mask of points with a stronger point within Chebyshev distance ``radius[i]`` of them.

    "Stronger": higher score, ties broken by lower index.  Every point is
    compared against all others (not only the kept ones), as a dense
    score-map NMS compares a pixel with its whole neighbourhood.
    """
    from scipy.spatial import cKDTree

    n = xy.shape[0]
    out = np.zeros(n, bool)
    if n < 2:
        return out
    rmax = float(np.max(radius))
    if not rmax > 0:
        return out
    pairs = cKDTree(xy).query_pairs(rmax, p=np.inf, output_type="ndarray")
    if pairs.size == 0:
        return out
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.abs(xy[i] - xy[j]).max(axis=1)
    i_weaker = (s[i] < s[j]) | ((s[i] == s[j]) & (i > j))
    weak = np.where(i_weaker, i, j)
    hit = d <= radius[weak]
    out[weak[hit]] = True
    return out


def nms_fixed(xy, scores, radius: float) -> np.ndarray:
    """Indices (best first) of the points that are the strongest within Chebyshev ``radius``.

    >>> xy = np.array([[0, 0], [2, 1], [10, 10], [13, 10]], float)
    >>> nms_fixed(xy, np.array([1.0, 2.0, 3.0, 1.0]), 3).tolist()
    [2, 1]
    """
    xy, s = _prep(xy, scores)
    if xy.shape[0] == 0:
        return _EMPTY.copy()
    keep = np.flatnonzero(~_suppressed(xy, s, np.full(xy.shape[0], float(radius))))
    return keep[np.lexsort((keep, -s[keep]))].astype(np.intp)


def local_texture(gray: np.ndarray, xy, window: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """(texture, brightness) at each point: local grey standard deviation and mean
    over a ``window`` x ``window`` box of the 2-D image ``gray``."""
    import cv2

    g = np.asarray(gray, np.float32)
    mean = cv2.boxFilter(g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    sq = cv2.boxFilter(g * g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
    xy, _ = _prep(xy)
    h, w = g.shape
    ix = np.clip(np.rint(xy[:, 0]).astype(np.intp), 0, w - 1)
    iy = np.clip(np.rint(xy[:, 1]).astype(np.intp), 0, h - 1)
    return std[iy, ix].astype(np.float64), mean[iy, ix].astype(np.float64)


def nms_adaptive(xy, scores, radius: float = 4.0, *, gray=None, texture=None, brightness=None,
                 threshold: float = 0.1, min_factor: float = 0.5, max_factor: float = 2.0) -> np.ndarray:
    """Adaptive-radius NMS with a dynamic score threshold (the mine-rescue paper §2.3 (3)).

    Each candidate ``i`` gets its own Chebyshev radius
    ``r_i = radius * clip(sqrt(t_i / median(t)) * (b_i / median(b)) ** 0.25, min_factor, max_factor)``
    where ``t`` is the local texture and ``b`` the local brightness: dense
    detections in textured, bright regions are thinned harder, while
    low-texture (and dark) regions keep closer keypoints.  It is kept when no
    stronger candidate lies within ``r_i`` and its score reaches the dynamic
    threshold ``tau_i = threshold * median(score) * clip(t_i / median(t), 0.25, 1)``
    (weak responses are removed, less strictly where texture is scarce).

    Texture and brightness come from ``gray`` (:func:`local_texture`:
    local standard deviation and mean, 15 px box) or are given directly;
    without either, texture is the local candidate density (neighbours within
    ``4 * radius``) and brightness is not used.  Returns indices, best first.

    >>> rng = np.random.default_rng(3)
    >>> # a dense textured cluster and a sparse area
    >>> xy = np.vstack([rng.uniform(0, 20, (200, 2)), rng.uniform(40, 100, (20, 2))])
    >>> s = rng.uniform(1, 2, 220)
    >>> tex = np.r_[np.full(200, 40.0), np.full(20, 5.0)]
    >>> idx = nms_adaptive(xy, s, 3, texture=tex)
    >>> bool((idx >= 200).sum() >= 19), bool((idx < 200).sum() < 60)
    (True, True)
    """
    xy, s = _prep(xy, scores)
    n = xy.shape[0]
    if n == 0:
        return _EMPTY.copy()
    if texture is None and gray is not None:
        texture, b = local_texture(gray, xy)
        brightness = b if brightness is None else brightness
    if texture is None:
        from scipy.spatial import cKDTree

        counts = cKDTree(xy).query_ball_point(xy, 4.0 * float(radius), p=np.inf, return_length=True)
        texture = np.asarray(counts, np.float64)
    t = np.asarray(texture, np.float64).reshape(-1)
    tn = t / max(float(np.median(t)), 1e-9)
    f = np.sqrt(np.maximum(tn, 0.0))
    if brightness is not None:
        b = np.asarray(brightness, np.float64).reshape(-1)
        f = f * (np.maximum(b, 1e-3) / max(float(np.median(b)), 1e-3)) ** 0.25
    r = float(radius) * np.clip(f, min_factor, max_factor)
    keep = ~_suppressed(xy, s, r)
    if threshold > 0:
        tau = float(threshold) * float(np.median(s)) * np.clip(tn, 0.25, 1.0)
        keep &= s >= tau
    idx = np.flatnonzero(keep)
    return idx[np.lexsort((idx, -s[idx]))].astype(np.intp)
