"""Descriptor matching between two :class:`~steadyframe.types.Features` sets.

Binary descriptors (ORB, AKAZE) are compared by Hamming distance, float ones
(SIFT) by L2.  ``method="bf"`` is OpenCV's brute-force matcher (exact);
``method="flann"`` is FLANN with an LSH index for binary descriptors and a
KD-tree forest for float ones (the comparative study).  Then, in this order:

1. Lowe's ratio test on the two nearest neighbours (``ratio=0`` disables it;
   the comparative study uses 0.7 / 0.75 / 0.8 / 0.85),
2. the mutual check (``a[i]``'s best match is ``b[j]`` and ``b[j]``'s best
   match is ``a[i]``),
3. keep the ``top_n`` best by distance (``0`` keeps all; the comparative study uses 100).

Matches are returned sorted by distance (ties: lower index in ``a`` first), as
a :class:`Matches` triple.  When FLANN cannot run (OpenCV raises, or the LSH
index would hold fewer than two descriptors) brute force matches instead; the
returned ``Matches.fallback`` says so and why, and a FLANN failure is logged
once per process.
"""

from __future__ import annotations

import logging

import cv2
import numpy as np

from .types import Features, OptionError

__all__ = ["match", "Matches", "METHODS"]

log = logging.getLogger(__name__)
_logged: set[str] = set()


class Matches(tuple):
    """``(ia, ib, dist)`` of :func:`match` (unpacks as a 3-tuple), with ``fallback``.

    ``fallback`` is empty when the requested matcher ran, else why brute force
    matched instead (e.g. ``"FLANN failed (...); brute force used"``).
    """

    def __new__(cls, ia, ib, dist, fallback: str = ""):
        self = super().__new__(cls, (ia, ib, dist))
        self.fallback = str(fallback)
        return self

    @property
    def ia(self) -> np.ndarray:
        return self[0]

    @property
    def ib(self) -> np.ndarray:
        return self[1]

    @property
    def dist(self) -> np.ndarray:
        return self[2]

METHODS = ("bf", "flann")

_FLANN_INDEX_KDTREE = 1
_FLANN_INDEX_LSH = 6


def _empty():
    return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0, np.float32)


def _descriptors(f: Features, binary: bool) -> np.ndarray | None:
    d = f.descriptors
    if d is None or len(f) == 0:
        return None
    d = np.asarray(d)
    if d.ndim != 2 or d.shape[0] == 0:
        return None
    dtype = np.uint8 if binary else np.float32
    return np.ascontiguousarray(d, dtype=dtype)


def _matcher(method: str, binary: bool):
    if method == "bf":
        return cv2.BFMatcher(cv2.NORM_HAMMING if binary else cv2.NORM_L2, crossCheck=False)
    if binary:
        index = dict(algorithm=_FLANN_INDEX_LSH, table_number=6, key_size=12, multi_probe_level=1)
    else:
        index = dict(algorithm=_FLANN_INDEX_KDTREE, trees=4)
    return cv2.FlannBasedMatcher(index, dict(checks=64))


def _knn(method: str, binary: bool, query: np.ndarray, train: np.ndarray, k: int):
    """(best index, best distance, second distance or inf, fallback reason) per query row.

    Indices are -1 where there is no match; the reason is "" unless FLANN was
    replaced by brute force.
    """
    n = query.shape[0]
    best = np.full(n, -1, np.intp)
    d1 = np.full(n, np.inf, np.float32)
    d2 = np.full(n, np.inf, np.float32)
    k = min(k, train.shape[0])
    why = ""
    if method == "flann" and binary and train.shape[0] < 2:
        # LSH needs a few entries; exact search is trivial here
        method, why = "bf", "FLANN LSH index needs two or more descriptors; brute force used"
    try:
        knn = _matcher(method, binary).knnMatch(query, train, k=k)
    except cv2.error as exc:
        if method == "bf":
            raise
        msg = str(exc).strip().splitlines()[-1][:120] if str(exc).strip() else "OpenCV error"
        why = f"FLANN failed ({msg}); brute force used"
        if "FLANN failed" not in _logged:
            _logged.add("FLANN failed")
            log.warning("%s (logged once)", why)
        knn = _matcher("bf", binary).knnMatch(query, train, k=k)
    for m in knn:
        if len(m) == 0:
            continue
        q = m[0].queryIdx
        best[q] = m[0].trainIdx
        d1[q] = m[0].distance
        if len(m) > 1:
            d2[q] = m[1].distance
    return best, d1, d2, why


def match(a: Features, b: Features, *, method: str = "bf", ratio: float = 0.8,
          mutual: bool = False, top_n: int = 0):
    """Match descriptors of ``a`` (previous frame) to those of ``b`` (current frame).

    Returns :class:`Matches` ``(ia, ib, dist)``: int indices into ``a`` and
    ``b`` and the float32 descriptor distance of each match (Hamming bits, or
    L2), best first; its ``fallback`` says why brute force stood in for FLANN,
    if it did.  Empty arrays (shape ``(0,)``) when either side has no
    descriptors or nothing survives the filters.  Unknown ``method`` raises
    :class:`~steadyframe.types.OptionError` listing the choices.

    >>> rng = np.random.default_rng(0)
    >>> d = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    >>> xy = np.zeros((50, 2), np.float32)
    >>> a = Features(xy, np.ones(50, np.float32), d, True)
    >>> b = Features(xy[::-1].copy(), np.ones(50, np.float32), d[::-1].copy(), True)
    >>> ia, ib, dist = match(a, b, ratio=0.8, mutual=True)
    >>> bool(np.all(ib == 49 - ia)), float(dist.max()), len(ia)
    (True, 0.0, 50)
    """
    if method not in METHODS:
        raise OptionError(f"unknown matcher {method!r}; choose one of: {', '.join(METHODS)}")
    ratio = float(ratio)
    if ratio < 0:
        raise OptionError(f"ratio must be 0 (off) or positive, got {ratio}")
    binary = bool(a.binary)
    if bool(b.binary) != binary:
        raise ValueError("cannot match binary descriptors against float ones")
    da, db = _descriptors(a, binary), _descriptors(b, binary)
    if da is None or db is None:
        return Matches(*_empty())
    if da.shape[1] != db.shape[1]:
        raise ValueError(f"descriptor sizes differ: {da.shape[1]} and {db.shape[1]}")

    best, d1, d2, why = _knn(method, binary, da, db, 2 if ratio > 0 else 1)
    keep = best >= 0
    if ratio > 0:
        # A lone candidate (second distance inf) passes: nothing to confuse it with.
        keep &= d1 < ratio * d2
    ia = np.flatnonzero(keep).astype(np.intp)
    ib = best[ia]
    dist = d1[ia]
    if mutual and ia.size:
        back, _, _, why_back = _knn(method, binary, db, da, 1)
        why = why or why_back
        ok = back[ib] == ia
        ia, ib, dist = ia[ok], ib[ok], dist[ok]
    if ia.size == 0:
        return Matches(*_empty(), why)
    order = np.lexsort((ia, dist))
    if top_n and top_n > 0:
        order = order[:int(top_n)]
    return Matches(ia[order], ib[order], dist[order].astype(np.float32), why)
