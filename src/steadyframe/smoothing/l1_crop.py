"""The L1-optimal camera path under the crop constraint.

Grundmann, Kwatra and Essa, "Auto-directed video stabilization with robust L1
optimal camera paths" (CVPR 2011): the stabilized view of frame ``t`` is a
crop window, a centred rectangle keeping ``crop`` of each side, moved into
the input frame by an update transform ``B_t`` (output pixels to input
pixels, similarity or affine).  One linear program over every ``B_t`` of a
window of frames minimises::

    w1 * sum |R_t| + w2 * sum |R_t+1 - R_t| + w3 * sum |R_t+2 - 2 R_t+1 + R_t|

with ``R_t = M_t B_t - B_t+1`` (``M_t`` the motion from frame ``t`` to
``t+1``: ``R_t = 0`` is an output that does not move between the two
frames), subject to

* the four corners of the crop window, moved by ``B_t``, inside the frame
  (a soft constraint with a steep penalty, so a frame that cannot be covered
  costs border rather than failure);
* proximity limits on ``B_t``'s rotation and (affine) skew; its scale is
  held at 1, so the output is zoomed by exactly ``1 / crop``.

The weights are ``0, 0.1, 10`` (:data:`WEIGHTS`), not the paper's ``10, 1,
100`` (:data:`PAPER_WEIGHTS`): the paper's first term prefers a camera that
stands still, which on a pan or a turn puts kinks into the path where each
still stretch starts and ends (two to seven times the residual jitter of the
weights used here on synthetic pans with vibration or impacts, about the same
on handheld shake, measured against the ideal frames).
Linear parts are weighted by the frame's half-diagonal so that every term is
in pixels at the frame corners.  A small pull of the window towards where
a Gaussian-smoothed path (of the smoother's radius) would put it chooses,
among the many paths that are equally smooth in the L1 sense, the one that
follows the camera's intended motion (and keeps the horizon where it was).
SciPy's HiGHS solves it.

Long clips are solved in overlapping windows; each window after the first
keeps the previous window's last three frames fixed, so the derivatives stay
continuous across the seam.  With a bounded lookahead the same program runs
in the model-predictive form: solve the frames known so far, commit the
first ones, slide.
"""

from __future__ import annotations

import logging
from collections import deque

import numpy as np

__all__ = ["WEIGHTS", "PAPER_WEIGHTS", "crop_constrained_path", "reference_updates", "CropPathStream",
           "update_to_correction", "DOF"]

log = logging.getLogger(__name__)

#: Weights of the first, second and third derivative terms (see the module's text).
WEIGHTS = (0.0, 0.1, 10.0)
#: The paper's weights: still stretches preferred.
PAPER_WEIGHTS = (10.0, 1.0, 100.0)
#: Penalty per pixel that a crop corner leaves the frame.
_OUTSIDE = 1000.0
#: Weight of the pull of the window towards the Gaussian-smoothed path's (per pixel at the corners).
_PULL = 0.03
#: Frames fixed at the start of a window after the first (continuity of D1..D3).
_SEAM = 3

#: Degrees of freedom of the update transform per motion model.
DOF = {"translation": "translation", "rigid": "similarity", "similarity": "similarity",
       "affine": "affine", "homography": "affine"}

# B = [[v0, v1, v2], [v3, v4, v5], [0, 0, 1]] in centred pixel coordinates; v = G p.
_G = {
    "translation": np.array([[0, 0], [0, 0], [1, 0], [0, 0], [0, 0], [0, 1]], float),
    "similarity": np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0],
                            [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]], float),
    "affine": np.eye(6),
}
_PROJ = {  # residual coordinates of each dof, from the 6 entries of a 2x3 affine residual
    "translation": np.array([[0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1]], float),
    "similarity": np.array([[0.5, 0, 0, 0, 0.5, 0], [0, -0.5, 0, 0.5, 0, 0],
                            [0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1]], float),
    "affine": np.eye(6),
}
_OFFSET = {  # v = G p + offset (translation only has fixed linear part I)
    "translation": np.array([1, 0, 0, 0, 1, 0], float),
    "similarity": np.zeros(6),
    "affine": np.zeros(6),
}


def _bounds(dof: str, max_zoom_change: float, max_angle: float) -> list[tuple[float, float]]:
    s, a = max_zoom_change, np.sin(max_angle)
    if dof == "translation":
        return [(None, None)] * 2
    if dof == "similarity":
        return [(1 - s, 1 + s), (-a, a), (None, None), (None, None)]
    return [(1 - s, 1 + s), (-a, a), (None, None), (-a, a), (1 - s, 1 + s), (None, None)]


def _centred(size) -> tuple[np.ndarray, np.ndarray]:
    w, h = size
    T = np.array([[1.0, 0, -(w - 1) / 2.0], [0, 1.0, -(h - 1) / 2.0], [0, 0, 1.0]])
    return T, np.linalg.inv(T)


def update_to_correction(v: np.ndarray, size, crop: float) -> np.ndarray:
    """Corrections (N, 3, 3), input to output pixels, zoom included, from update parameters (N, 6)."""
    T, Ti = _centred(size)
    B = np.zeros((len(v), 3, 3))
    B[:, 0, :] = v[:, 0:3]
    B[:, 1, :] = v[:, 3:6]
    B[:, 2, 2] = 1.0
    Z = np.diag([1.0 / crop, 1.0 / crop, 1.0])
    W = Ti @ Z @ np.linalg.inv(B) @ T
    return W / W[:, 2:3, 2:3]


def _solve(motions: np.ndarray, size, crop: float, dof: str, fixed: np.ndarray | None,
           weights=WEIGHTS, reference: np.ndarray | None = None, max_zoom_change: float = 0.0,
           max_angle: float = np.deg2rad(8.0)) -> np.ndarray:
    """Update parameters v (n, 6) of one window of n = len(motions) + 1 frames.

    ``reference`` (n, 6): the update transforms the window is pulled towards
    (entries as ``v``; None: the centred, upright window).
    """
    import scipy.sparse as sp  # imported here: scipy.optimize is slow to import
    from scipy.optimize import linprog

    n = len(motions) + 1
    G, off = _G[dof], _OFFSET[dof]
    k = G.shape[1]
    w, h = size
    T, Ti = _centred(size)
    L = 0.5 * float(np.hypot(w, h))
    nr = n - 1
    if nr < 1:
        return _fallback(n, dof, fixed)
    # residual r_t = Pr Wt (K_t (G p_t + off) + m_t - (G p_t+1 + off)) = A_t p_t + Bm p_t+1 + c_t, in the
    # dof's own coordinates (Pr), linear entries weighted by L (pixels at the frame corners)
    Wt = np.array([L, L, 1.0, L, L, 1.0])
    Pr = _PROJ[dof] * Wt[None, :]
    M = T[None] @ np.asarray(motions, float).reshape(-1, 3, 3) @ Ti[None]
    M = M / M[:, 2:3, 2:3]
    K = np.zeros((nr, 6, 6))
    for i in range(2):
        for j in range(3):
            for l in range(2):
                K[:, 3 * i + j, 3 * l + j] = M[:, i, l]
    m = np.zeros((nr, 6))
    m[:, 2], m[:, 5] = M[:, 0, 2], M[:, 1, 2]
    A = np.einsum("dx,txy,yk->tdk", Pr, K, G)
    Bm = -Pr @ G
    c = (np.einsum("dx,txy,y->td", Pr, K, off) + (m - off) @ Pr.T).reshape(-1)
    d = Pr.shape[0]
    R = (sp.hstack([sp.block_diag(list(A), format="csr"), sp.csr_matrix((d * nr, k))], format="csr")
         + sp.hstack([sp.csr_matrix((d * nr, k)), sp.kron(sp.eye(nr), Bm, format="csr")], format="csr"))
    blocks = [(R, c, weights[0])]
    for order in (1, 2):
        if nr - order < 1:
            continue
        coef = {1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0]}[order]
        D = sp.kron(sp.diags(coef, list(range(order + 1)), shape=(nr - order, nr)), sp.eye(d), format="csr")
        blocks.append((D @ R, D @ c, weights[order]))
    # crop corners: rows Q p_t + q0 within [-(w-1)/2, (w-1)/2] x [-(h-1)/2, (h-1)/2]
    hx, hy = crop * w / 2.0, crop * h / 2.0
    sel = np.zeros((8, 6))
    lim1 = np.zeros(8)
    for ci, (x, y) in enumerate([(-hx, -hy), (hx, -hy), (-hx, hy), (hx, hy)]):
        for j in range(2):  # output coordinate j of B q = v[3j] x + v[3j+1] y + v[3j+2]
            sel[2 * ci + j, 3 * j:3 * j + 3] = (x, y, 1.0)
            lim1[2 * ci + j] = (w - 1) / 2.0 if j == 0 else (h - 1) / 2.0
    Q = sp.kron(sp.eye(n), sel @ G, format="csr")
    q0 = np.tile(sel @ off, n)
    qlim = np.tile(lim1, n)
    # pull of the window (all six entries of B, linear ones at the corners) towards the reference
    Wd = np.diag(Wt)
    P = sp.kron(sp.eye(n), Wd @ G, format="csr")
    ref_v = np.tile(np.array([1.0, 0, 0, 0, 1.0, 0]), (n, 1)) if reference is None else \
        np.asarray(reference, dtype=np.float64).reshape(n, 6)
    target = ((off[None, :] - ref_v) @ Wd).reshape(-1)
    # Equality form (faster with HiGHS than two-sided slacks): D p + c = u - v, u, v >= 0, cost w (u + v).
    # Variables: p (k n) | u, v per residual block | centre u, v (2 n each) | crop slack (8 n).
    eq_blocks = blocks + [(P, target, _PULL)]
    sizes = [blk[0].shape[0] for blk in eq_blocks]
    nv = k * n + 2 * sum(sizes) + 8 * n
    cost = np.zeros(nv)
    eq_rows, eq_rhs = [], []
    pos = k * n
    for (D, dc, wgt), m in zip(eq_blocks, sizes):
        I = sp.eye(m, format="csr")
        eq_rows.append(sp.hstack([D, sp.csr_matrix((m, pos - k * n)), -I, I,
                                  sp.csr_matrix((m, nv - pos - 2 * m))], format="csr"))
        eq_rhs.append(-dc)
        cost[pos:pos + 2 * m] = wgt
        pos += 2 * m
    Sx = sp.hstack([sp.csr_matrix((8 * n, pos)), sp.eye(8 * n, format="csr")], format="csr")
    Qx = sp.hstack([Q, sp.csr_matrix((8 * n, nv - k * n))], format="csr")
    cost[pos:] = _OUTSIDE
    A_eq = sp.vstack(eq_rows, format="csc")
    b_eq = np.concatenate(eq_rhs)
    A = sp.vstack([Qx - Sx, -Qx - Sx], format="csc")
    b = np.concatenate([qlim - q0, qlim + q0])
    bnds = _bounds(dof, max_zoom_change, max_angle) * n + [(0, None)] * (nv - k * n)
    if fixed is not None:
        for t, pt in enumerate(fixed):
            for j in range(k):
                bnds[k * t + j] = (float(pt[j]), float(pt[j]))
    for method in ("highs", "highs-ipm"):  # HiGHS' default choice now and then stops unsolved
        res = linprog(cost, A_ub=A, b_ub=b, A_eq=A_eq, b_eq=b_eq, bounds=bnds, method=method)
        if res.status == 0 and res.x is not None:
            break
    if res.status != 0 or res.x is None:
        log.warning("crop-constrained path: linear program failed (%s); these frames keep the crop "
                    "without correction", res.message)
        return _fallback(n, dof, fixed)
    return res.x[:k * n].reshape(n, k)


def _fallback(n: int, dof: str, fixed: np.ndarray | None) -> np.ndarray:
    """No correction (the crop window centred), after the fixed frames: never a border."""
    p = np.tile(_identity_p(dof), (n, 1))
    if fixed is not None:
        p[:len(fixed)] = fixed[:n]
    return p


def _identity_p(dof: str) -> np.ndarray:
    return {"translation": np.zeros(2), "similarity": np.array([1.0, 0, 0, 0]),
            "affine": np.array([1.0, 0, 0, 0, 1.0, 0])}[dof]


def _to_v(p: np.ndarray, dof: str) -> np.ndarray:
    return p @ _G[dof].T + _OFFSET[dof]


def reference_updates(motions: np.ndarray, size, radius: int) -> np.ndarray:
    """The update transforms (N, 6, entries as ``v``) that a Gaussian-smoothed path of ``radius`` would give."""
    from .gaussian import gaussian_corrections

    T, Ti = _centred(size)
    B = T[None] @ np.linalg.inv(gaussian_corrections(motions, size, radius)) @ Ti[None]  # centred out -> in
    B = B / B[:, 2:3, 2:3]
    return B[:, :2, :].reshape(-1, 6)


def crop_constrained_path(motions: np.ndarray, size, crop: float, *, dof: str = "similarity",
                          window: int = 240, overlap: int = 60, weights=WEIGHTS,
                          reference_radius: int | None = 30) -> np.ndarray:
    """Corrections (N, 3, 3) of the L1-optimal path that keeps a ``crop`` window inside every frame.

    ``motions`` (N-1, 3, 3) maps frame ``t`` to ``t + 1``; ``crop`` in (0, 1]
    is the kept fraction of each side (the output is zoomed by ``1 / crop``);
    ``dof`` is ``translation``, ``similarity`` or ``affine``.  Clips longer
    than ``window`` frames are solved in windows overlapping by ``overlap``.
    ``reference_radius``: radius of the Gaussian path the window is pulled
    towards (None: the centred, upright window).
    """
    motions = np.asarray(motions, dtype=np.float64).reshape(-1, 3, 3)
    n = len(motions) + 1
    if dof not in _G:
        raise ValueError(f"unknown degrees of freedom {dof!r}")
    from .._windows import solve_in_windows

    ref = None if reference_radius is None or n < 2 else reference_updates(motions, size, reference_radius)
    p = solve_in_windows(n, _G[dof].shape[1],
                         lambda a, b, fixed: _solve(motions[a:b - 1], size, crop, dof, fixed, weights,
                                                    None if ref is None else ref[a:b]),
                         window=window, overlap=overlap, seam=_SEAM)
    return update_to_correction(_to_v(p, dof), size, crop)


class CropPathStream:
    """The crop-constrained path frame by frame, ``lookahead`` frames late (model-predictive).

    :meth:`push` takes each frame's motion from the previous frame (None for
    the first) and returns ``(index, correction)`` pairs in order; every
    ``step`` frames one program is solved over the frames known so far
    (starting from the last three committed ones, kept fixed), the window
    pulled towards the Gaussian path of ``reference_radius`` over the frames
    it holds.
    """

    def __init__(self, size, crop: float, *, dof: str = "similarity", lookahead: int = 15,
                 weights=WEIGHTS, reference_radius: int | None = 30):
        self.size, self.crop, self.dof, self.weights = size, float(crop), dof, weights
        self.reference_radius = reference_radius
        self.lookahead = int(lookahead)
        self.step = max(1, self.lookahead // 4)
        self._motions: deque = deque()         # motions of frames [base, latest]
        self._base = 0                          # index of the first frame in the window
        self._fixed: np.ndarray | None = None   # committed parameters of the seam frames
        self._ready: deque = deque()            # (index, v) decided, not yet due
        self.n = 0

    def push(self, motion) -> list[tuple[int, np.ndarray]]:
        if self.n > 0:
            self._motions.append(np.asarray(motion, dtype=np.float64))
        self.n += 1
        out = []
        due = self.n - 1 - self.lookahead  # the frame whose output is due now
        if due >= 0:
            if not self._ready or self._ready[-1][0] < due:
                self._plan(final=False)
            out = self._take(due)
        return out

    def flush(self) -> list[tuple[int, np.ndarray]]:
        if self.n == 0:
            return []
        if not self._ready or self._ready[-1][0] < self.n - 1:
            self._plan(final=True)
        return self._take(self.n - 1)

    def _take(self, upto: int) -> list[tuple[int, np.ndarray]]:
        out = []
        while self._ready and self._ready[0][0] <= upto:
            i, v = self._ready.popleft()
            out.append((i, update_to_correction(v[None], self.size, self.crop)[0]))
        return out

    def _plan(self, *, final: bool) -> None:
        first_new = self._base + (0 if self._fixed is None else len(self._fixed))
        motions = np.stack(list(self._motions)) if self._motions else np.zeros((0, 3, 3))
        ref = None if self.reference_radius is None or not len(motions) else \
            reference_updates(motions, self.size, self.reference_radius)
        sol = _solve(motions, self.size, self.crop, self.dof, self._fixed, self.weights, ref)
        last = self.n - 1 if final else min(self.n - 1, first_new + self.step - 1)
        for i in range(first_new, last + 1):
            self._ready.append((i, _to_v(sol[i - self._base][None], self.dof)[0]))
        # slide: keep the last committed frames as the next window's fixed seam
        seam_start = max(self._base, last + 1 - _SEAM)
        self._fixed = sol[seam_start - self._base:last + 1 - self._base]
        drop = seam_start - self._base
        for _ in range(drop):
            self._motions.popleft()
        self._base = seam_start
