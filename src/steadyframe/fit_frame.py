"""``fit``: the smoothed path bent into the frame, with the zoom as one more thing to optimise.

A border policy for users who would rather keep more of the field of view
than zoom as far as the smoothed path needs.  Each output frame ``t`` gets an
adjustment ``U_t`` in its own output coordinates (a similarity about the
frame centre: scale, rotation, shift), applied after the smoothed path's
correction ``W_t``: the output samples the input through ``W_t^-1 U_t``.
One quadratic program over a window of frames chooses every ``U_t`` to
minimise

* the adjustment's rotation and shift, their first and second differences
  (so that a frame leaves the smoothed path only as much as it must, and
  slowly: the path stays as steady as the crop allows);
* the first and second differences of its scale (no breathing);

  the second differences weighed as changes over a third of the smoothing
  radius (:func:`weights`), so that what the adjustment adds changes more
  slowly than the shake the smoother removed;
* ``zoom_cost`` times the zoom, ``1 / scale`` (the wider view is worth that
  much: at 0 the zoom is whatever the smoothed path needs, larger values
  trade steadiness for field of view);

subject to the four corners of the output, mapped into the input frame,
staying inside it (exact for affine and perspective corrections), the zoom
between 1 and ``max_zoom``.  Where the smoothed path already fits at little
zoom it is kept; where it would need more, the program weighs a larger zoom
against bending the path, the way the crop-constrained camera paths of
Grundmann, Kwatra and Essa, "Auto-directed video stabilization with robust L1
optimal camera paths" (CVPR 2011), let the crop shape the path, here with
quadratic terms so that the bends are smooth rather than kinked.

Clarabel (an interior-point solver) solves each program.  Long clips are
solved in overlapping windows, each after the first starting from the last
frames of the previous one held fixed; a bounded lookahead runs the same
program in the model-predictive form (solve the frames known so far, commit
the first ones, slide).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._windows import solve_in_windows
from .render import BORDERS, AdaptiveBorder, BorderPolicy, ZoomStream
from .trajectory import centre_matrix

__all__ = ["FitBorder", "FitStream", "fit_corrections", "weights"]

log = logging.getLogger(__name__)

#: Weight of the adjustment's rotation and shift themselves (corner pixels), against their first differences.
SIZE_WEIGHT = 0.01


def weights(time_scale: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Weights of the adjustment's rotation and shift (themselves, 1st and 2nd differences) and of its
    scale (1st and 2nd differences), for changes over about ``time_scale`` frames.

    The second differences weigh ``time_scale ** 2`` times the first: an
    adjustment that changes faster than that (shake, breathing) costs more
    than one that drifts.
    """
    t2 = float(time_scale) ** 2
    return (SIZE_WEIGHT, 1.0, t2), (1.0, t2)


#: The zoom cost used for ``zoom_cost=0``: enough to choose the least zoom among equally steady paths.
LEAST_COST = 0.002
#: Frames of the previous window held fixed at the start of the next (continuity of the differences).
SEAM = 3
#: Fewest future frames the model-predictive stream works with.
MIN_LOOKAHEAD = 8
#: Largest rotation of the adjustment (its sine).
_MAX_TURN = 0.3
_K = 4  # unknowns per frame: scale a, rotation b (a = s cos, b = s sin), shift ux, uy


def _adjustment(u: np.ndarray, size) -> np.ndarray:
    """Pixel-coordinate matrices (N, 3, 3) of adjustments ``u`` (N, 4), centred parameters."""
    T = centre_matrix(size)
    U = np.zeros((len(u), 3, 3))
    U[:, 0, 0], U[:, 0, 1], U[:, 0, 2] = u[:, 0], -u[:, 1], u[:, 2]
    U[:, 1, 0], U[:, 1, 1], U[:, 1, 2] = u[:, 1], u[:, 0], u[:, 3]
    U[:, 2, 2] = 1.0
    return np.linalg.inv(T)[None] @ U @ T[None]


def _apply(W: np.ndarray, u: np.ndarray, size) -> np.ndarray:
    """Corrections ``U^-1 W``: the output samples the input through ``W^-1 U``."""
    out = np.linalg.inv(_adjustment(u, size)) @ W
    return out / out[:, 2:3, 2:3]


def _corner_rows(W: np.ndarray, size) -> tuple[np.ndarray, np.ndarray]:
    """``(G, h)`` with ``G[t] u_t <= h[t]`` (16 rows a frame) iff frame ``t``'s output corners land inside it."""
    w, h = size
    Tinv = np.linalg.inv(centre_matrix(size))
    H = np.linalg.inv(W) @ Tinv[None]                       # centred output -> input pixels, (N, 3, 3)
    lo_x, hi_x, lo_y, hi_y = -0.5, w - 0.5, -0.5, h - 0.5
    sides = np.array([[1.0, 0, -lo_x], [-1.0, 0, hi_x], [0, 1.0, -lo_y], [0, -1.0, hi_y]])  # g . P >= 0
    e = np.einsum("sj,njk->nsk", sides, H)                  # (N, 4 sides, 3): g.H[:, 0], g.H[:, 1], g.H[:, 2]
    e0, e1, e2 = e[..., 0], e[..., 1], e[..., 2]
    rows, rhs = [], []
    for dx, dy in ((-w / 2.0, -h / 2.0), (w / 2.0, -h / 2.0), (-w / 2.0, h / 2.0), (w / 2.0, h / 2.0)):
        coef = np.stack([e0 * dx + e1 * dy, -e0 * dy + e1 * dx, e0, e1], axis=-1)  # (N, 4, 4)
        rows.append(-coef)
        rhs.append(e2)
    return np.concatenate(rows, axis=1), np.concatenate(rhs, axis=1)   # (N, 16, 4), (N, 16)


def _differences(n: int, order: int):
    import scipy.sparse as sp

    if order == 0:
        return sp.eye(n, format="csr")
    coef = {1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0]}[order]
    return sp.diags(coef, list(range(order + 1)), shape=(n - order, n), format="csr")


def fit_corrections(corrections: np.ndarray, size, *, max_zoom: float, zoom_cost: float, time_scale: float,
                    fixed: np.ndarray | None = None) -> np.ndarray | None:
    """Adjustments ``u`` (N, 4) of one window of corrections, or None when the solver fails.

    ``time_scale`` (frames) sets the :func:`weights`; ``fixed`` (k, 4) holds
    the first ``k`` frames' adjustments (a seam).
    """
    import scipy.sparse as sp
    import clarabel

    W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
    n = len(W)
    if n == 0:
        return np.zeros((0, _K))
    L = 0.5 * float(np.hypot(*size))
    # unknowns z = u * D: scale and rotation in corner pixels, shifts in pixels (a well-scaled program)
    D = np.tile([L, L, 1.0, 1.0], n)
    nv = _K * n

    def pick(j):  # component j of every frame
        return sp.csr_matrix((np.ones(n), (np.arange(n), _K * np.arange(n) + j)), shape=(n, nv))

    P = sp.csr_matrix((nv, nv))
    # rotation and shifts: themselves and their differences; the scale: its differences only
    deviation, breathing = weights(time_scale)
    for components, wts, first in (((1, 2, 3), deviation, 0), ((0,), breathing, 1)):
        for j in components:
            for order, wgt in enumerate(wts, start=first):
                if wgt and n > order:
                    DS = _differences(n, order) @ pick(j)
                    P = P + 2.0 * wgt * (DS.T @ DS)
    P = (P + 1e-9 * sp.eye(nv)).tocsc()
    q = np.zeros(nv)
    # zoom 1/a ~ 2 - a about a = 1: its cost is linear in a (at 0, just enough to pick the least zoom)
    q[0::_K] = -max(float(zoom_cost), LEAST_COST)
    G, h = _corner_rows(W, size)
    A_in = [sp.block_diag(list(G / D.reshape(n, 1, _K)), format="csr")]
    b_in = [h.reshape(-1)]
    a_rows, b_rows = pick(0), pick(1)
    A_in += [a_rows, -a_rows, b_rows, -b_rows]
    b_in += [np.full(n, L), np.full(n, -L / max_zoom), np.full(n, _MAX_TURN * L), np.full(n, _MAX_TURN * L)]
    blocks, rhs, cones = [], [], []
    if fixed is not None and len(fixed):
        k = min(len(fixed), n)
        idx = np.arange(_K * k)
        blocks.append(sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), idx)), shape=(len(idx), nv)))
        rhs.append(np.asarray(fixed, dtype=np.float64)[:k].reshape(-1) * D[:len(idx)])
        cones.append(clarabel.ZeroConeT(len(idx)))
    A_ineq = sp.vstack(A_in, format="csr")
    blocks.append(A_ineq)
    rhs.append(np.concatenate(b_in))
    cones.append(clarabel.NonnegativeConeT(A_ineq.shape[0]))
    A = sp.vstack(blocks, format="csc")
    b = np.concatenate(rhs)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solution = clarabel.DefaultSolver(sp.triu(P, format="csc"), q, A, b, cones, settings).solve()
    if solution.status not in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
        log.warning("fit border: the program over %d frames ended %s", n, solution.status)
        return None
    u = np.asarray(solution.x, dtype=np.float64).reshape(n, _K) / D.reshape(n, _K)
    u[:, 0] = np.clip(u[:, 0], 1.0 / max_zoom, 1.0)
    return u


def _safe(W: np.ndarray, u: np.ndarray, size, max_zoom: float) -> tuple[np.ndarray, np.ndarray]:
    """Corrections and zooms of adjustments ``u``, each frame made border-free by a last touch of zoom.

    The program's answer is inside the frame to its tolerance; a frame that
    still leaves a sliver is zoomed just enough about its centre (never above
    ``max_zoom``; the warp replicates the edge beyond that).
    """
    from .warp import required_zoom, zoom_matrix

    out = _apply(W, u, size)
    extra = np.clip(required_zoom(out, size), 1.0, None)
    extra = np.where(np.isfinite(extra), extra, 1.0)
    zoom = np.minimum(extra / u[:, 0], max_zoom)
    extra = zoom * u[:, 0]
    if np.any(extra > 1.0):
        out = np.stack([zoom_matrix(e, size) @ m if e > 1.0 else m for e, m in zip(extra, out)])
    return out, zoom


@BORDERS.register("fit")
@dataclass(frozen=True)
class FitBorder(BorderPolicy):
    """No border, the zoom and the path chosen together: more field of view for a little steadiness.

    ``zoom_cost`` says how much the wider view is worth (0: the zoom the
    smoothed path needs, as ``adaptive``; larger: less zoom, the path bent
    into the frame instead), never above ``max_zoom``.  See
    :mod:`steadyframe.fit_frame`.
    """

    zoom_cost: float = 1.0
    window: int = 300
    overlap: int = 60

    name: ClassVar[str] = "fit"
    warp_mode: ClassVar[str] = "replicate"  # a safety net against sub-pixel slivers

    @property
    def time_scale(self) -> float:
        """Frames over which the adjustment may change freely: a third of the smoothing radius."""
        return max(1.0, self.radius / 3.0)

    @property
    def lag(self) -> int:  # type: ignore[override]
        """Future corrections the stream waits for when it may (twice the radius); the plan looks a window ahead."""
        return 2 * max(1, self.radius)

    def _window(self, W: np.ndarray, fixed: np.ndarray | None) -> np.ndarray:
        u = fit_corrections(W, self.size, max_zoom=self.max_zoom, zoom_cost=self.zoom_cost,
                            time_scale=self.time_scale, fixed=fixed)
        if u is None:  # the adaptive policy's decision for these frames: never a border
            adapted, _ = AdaptiveBorder(self.size, max_zoom=self.max_zoom, radius=self.radius).plan(W)
            u = _as_adjustment(W, adapted, self.size)
            if fixed is not None:
                u[:len(fixed)] = fixed[:len(u)]
        return u

    def plan(self, corrections: np.ndarray, weak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
        if len(W) == 0:
            return W, np.zeros(0)
        u = solve_in_windows(len(W), _K, lambda a, b, fixed: self._window(W[a:b], fixed),
                             window=self.window, overlap=self.overlap, seam=SEAM)
        return _safe(W, u, self.size, self.max_zoom)

    def stream(self, lookahead: int | None = None) -> ZoomStream:
        """The program solved ahead over ``lookahead`` frames; with fewer than
        :data:`MIN_LOOKAHEAD` (or None), the ``adaptive`` policy's frame-by-frame rule."""
        if lookahead is None or lookahead < MIN_LOOKAHEAD:
            return AdaptiveBorder(self.size, max_zoom=self.max_zoom, radius=self.radius).stream(lookahead)
        return FitStream(self, lookahead=int(lookahead))


def _as_adjustment(W: np.ndarray, out: np.ndarray, size) -> np.ndarray:
    """The similarity adjustments ``u`` closest to taking corrections ``W`` to ``out`` (``out = U^-1 W``)."""
    T = centre_matrix(size)
    U = T[None] @ W @ np.linalg.inv(out) @ np.linalg.inv(T)[None]
    U = U / U[:, 2:3, 2:3]
    a = 0.5 * (U[:, 0, 0] + U[:, 1, 1])
    b = 0.5 * (U[:, 1, 0] - U[:, 0, 1])
    return np.stack([a, b, U[:, 0, 2], U[:, 1, 2]], axis=1)


class FitStream(ZoomStream):
    """:class:`FitBorder` frame by frame, ``lookahead`` frames late (model-predictive).

    When the oldest waiting frame is due, one program is solved over the
    frames known so far (starting from the last committed ones, held fixed)
    and its first ``lookahead / 4`` frames are committed: no frame waits for
    more than ``lookahead`` later ones.
    """

    def __init__(self, policy: FitBorder, *, lookahead: int):
        self._p = policy
        self.lookahead = int(lookahead)
        self.step_frames = max(1, self.lookahead // 4)
        self._W: deque = deque()          # corrections of frames [base, received)
        self._base = 0
        self._fixed: np.ndarray | None = None
        self._ready: deque = deque()      # (correction, zoom) committed, not yet returned
        self._committed = 0               # frames committed
        self._received = 0

    def push(self, correction: np.ndarray, weak: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
        self._W.append(np.asarray(correction, dtype=np.float64))
        self._received += 1
        if self._received - self._committed > self.lookahead:  # the oldest waiting frame is due
            self._plan(final=False)
        return self._take()

    def flush(self) -> list[tuple[np.ndarray, float]]:
        if self._received > self._committed:
            self._plan(final=True)
        return self._take()

    def _take(self) -> list[tuple[np.ndarray, float]]:
        out = list(self._ready)
        self._ready.clear()
        return out

    def _plan(self, *, final: bool) -> None:
        W = np.stack(list(self._W))
        u = self._p._window(W, self._fixed)
        first = self._committed - self._base
        last = len(W) if final else min(len(W), first + self.step_frames)
        out, zoom = _safe(W[first:last], u[first:last], self._p.size, self._p.max_zoom)
        self._ready.extend(zip(out, (float(z) for z in zoom)))
        self._committed = self._base + last
        seam = max(0, last - SEAM)
        self._fixed = u[seam:last]
        for _ in range(seam):
            self._W.popleft()
        self._base += seam
