"""``fit``, the default border policy: the smoothed path bent into the frame, the zoom chosen with it.

No border ever, at the least zoom worth its price.  Each output frame ``t``
gets an adjustment ``U_t`` in its own output coordinates (a similarity about
the frame centre: scale, rotation, shift), applied after the smoothed path's
correction ``W_t``: the output samples the input through ``W_t^-1 U_t``.
One quadratic program over a window of frames chooses every ``U_t`` to
minimise

* the shake the adjustment adds: each of its parameters minus a slow trend
  (the Hodrick-Prescott trend with the cut-off of a Gaussian of a quarter of
  the smoothing radius, that of the lightly smoothed path; :func:`shake`),
  squared, as the mean displacement over the frame's area in percent of its
  half-diagonal.  What changes more slowly than that costs nothing: a frame
  may drift slowly away from the smoothed path, or zoom in and out slowly,
  where that saves zoom, but it may not wobble or breathe;
* the zoom, at a price per percent of ``zoom_cost`` times the shake left in
  the window (over a floor, :data:`FLOOR`, the steadiness a motion estimate
  can vouch for): at 0 the least zoom that adds no shake; at 0.1 (the
  default) a percent of zoom must remove a tenth of the shake left to be
  worth it, so the zoom stops where more of it would buy little; larger
  values (up to 1; beyond, the price outruns the shake on sparse jolts and
  the path keeps them) trade steadiness for field of view.  A price relative
  to the shake keeps the trade alike on a clip with a few small jolts and on
  one with a lot of sway (an absolute price would give up the small jolts
  for almost nothing); it is found by majorisation (a few programs, each
  pricing the zoom at the last one's shake);
* a tie-breaker (:data:`TIE_WEIGHT`) on the rotation and shift themselves;

subject to the four corners of the output, mapped into the input frame,
staying inside it (exact for affine and perspective corrections), and the
output's magnification at most ``max_zoom`` (the smoothed path's own scale
included: where it shrinks the frame, the adjustment may zoom past the cap to
make up for it, where it magnifies, the adjustment may zoom out; the zoom
reported is the magnification).  Where the smoothed path already fits at little
zoom it is kept; where it would need more, the program weighs a larger zoom
against bending the path (slowly: that is free), the way the crop-constrained
camera paths of Grundmann, Kwatra and Essa, "Auto-directed video
stabilization with robust L1 optimal camera paths" (CVPR 2011), let the crop
shape the path, here with quadratic terms so that the bends are smooth
rather than kinked.  Every term is in units of the frame's size, so a clip
gets the same trade at any resolution.

The trends are unknowns of the program beside the adjustments, which keeps
it banded: Clarabel (an interior-point solver) solves each one.  Long clips are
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

__all__ = ["FitBorder", "FitStream", "fit_corrections", "shake", "trend_weight"]

log = logging.getLogger(__name__)

#: A tie-breaker on the adjustment's rotation and shift themselves (percent of the half-diagonal, squared),
#: against the shake it adds: small enough never to keep shake in the output, it only picks, among equally
#: steady paths, the one nearest the smoothed path.
TIE_WEIGHT = 1e-6
#: Weight of the adjustment's scale and rotation (in pixels at the frame corners) against its shift: the mean
#: squared displacement they cause over the frame's area is a third of that at the corners.
TURN_WEIGHT = 1.0 / 3.0


def trend_weight(time_scale: float) -> float:
    """Weight ``lam`` of the trend's second differences for a cut-off like a Gaussian of sigma ``time_scale``.

    The trend minimising ``|x - s|^2 + lam |D2 s|^2`` (Hodrick and Prescott's
    filter) passes half of a frequency ``w`` where ``lam w^4 = 1``; a Gaussian
    of sigma ``t`` passes half at ``w = sqrt(2 ln 2) / t``.
    """
    return (max(float(time_scale), 1e-3) / np.sqrt(2.0 * np.log(2.0))) ** 4


def shake(x, time_scale: float) -> np.ndarray:
    """The shake in signal(s) ``x`` (N, ...) along axis 0: ``x`` minus its slow part at ``time_scale`` frames.

    The slow part is the Hodrick-Prescott trend of :func:`trend_weight`; a
    constant or a straight line is all slow, a wobble of a few frames nearly
    all shake.

    >>> t = np.arange(60.0)
    >>> bool(np.allclose(shake(3.0 + 0.5 * t, 8.0), 0.0, atol=1e-9))
    True
    >>> bool(np.abs(shake(np.sin(t), 8.0)).mean() > 0.6)     # period 6 frames
    True
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if n < 3:
        return np.zeros_like(x)
    D2 = _differences(n, 2)
    trend = spsolve((sp.eye(n) + trend_weight(time_scale) * (D2.T @ D2)).tocsc(), x.reshape(n, -1))
    return x - np.asarray(trend).reshape(x.shape)


#: Shake (percent of the half-diagonal, RMS) below which a path is as steady as a motion estimate can tell:
#: the zoom's price never falls below ``zoom_cost`` times its square.
FLOOR = 0.03
#: Rounds of pricing the zoom at the shake left, and the change in that shake that ends them.
PRICE_ROUNDS = 4
PRICE_TOLERANCE = 0.1
#: The zoom cost used for ``zoom_cost=0``: enough to choose the least zoom among equally steady paths.
LEAST_COST = 0.002
#: Fewest frames of the previous window held fixed at the start of the next (continuity).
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


def _solve(P, q, A, b, cones) -> np.ndarray | None:
    """Clarabel's solution of ``min x'Px/2 + q'x, Ax + s = b, s in cones``, or None."""
    import clarabel

    for equilibrate in (False, True):  # the program is well scaled; the solver's own scaling can stall it
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.equilibrate_enable = equilibrate
        solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        if solution.status in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved):
            return np.asarray(solution.x, dtype=np.float64)
    return None


def fit_corrections(corrections: np.ndarray, size, *, max_zoom: float, zoom_cost: float, time_scale: float,
                    fixed: np.ndarray | None = None) -> np.ndarray | None:
    """Adjustments ``u`` (N, 4) of one window of corrections, or None when the solver fails.

    ``time_scale`` (frames) says what counts as slow (:func:`shake`);
    ``fixed`` (k, 4) holds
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
    nv = 2 * _K * n  # the adjustments, then their trends
    pct = 100.0 / L  # pixels at the frame corners -> percent of the half-diagonal: the same trade at every size

    def pick(j):  # component j of every frame (j >= 4: the trend of component j - 4)
        base, j = divmod(j, _K)
        return sp.csr_matrix((np.ones(n), (np.arange(n), base * _K * n + _K * np.arange(n) + j)), shape=(n, nv))

    # the shake the adjustment adds: each component z_j against a slow trend t_j (unknowns 4n..8n, the
    # Hodrick-Prescott trend at time_scale), in percent of the half-diagonal, averaged over the frame's area
    lam = trend_weight(time_scale)
    P = sp.csr_matrix((nv, nv))
    D2 = _differences(n, 2) if n > 2 else None
    for j in range(_K):
        wgt = TURN_WEIGHT if j < 2 else 1.0
        shake_j = pick(j) - pick(_K + j)
        P = P + 2.0 * wgt * pct ** 2 * (shake_j.T @ shake_j)
        if D2 is not None:
            DS = D2 @ pick(_K + j)
            P = P + 2.0 * wgt * lam * pct ** 2 * (DS.T @ DS)
    energy = P.tocsr()
    for j in range(1, _K):  # a tie-breaker: among equally steady paths, the one nearest the smoothed path
        P = P + 2.0 * TIE_WEIGHT * pct ** 2 * (pick(j).T @ pick(j))
    # a regulariser on the unknowns near zero (rotations, shifts and their trends), not on the scales (near L)
    small = np.ones(nv)
    small[0:nv:_K] = 0.0
    P = (P + sp.diags(1e-9 * small)).tocsc()
    G, h = _corner_rows(W, size)
    corners = sp.block_diag(list(G / D.reshape(n, 1, _K)), format="csr")
    A_in = [sp.hstack([corners, sp.csr_matrix((corners.shape[0], nv - _K * n))], format="csr")]
    b_in = [h.reshape(-1)]
    a_rows, b_rows = pick(0), pick(1)
    low, high = _scale_bounds(W, max_zoom)
    A_in += [a_rows, -a_rows, b_rows, -b_rows]
    b_in += [high * L, -low * L, np.full(n, _MAX_TURN * L), np.full(n, _MAX_TURN * L)]
    blocks, rhs, cones = [], [], []
    A_ineq, b_ineq = sp.vstack(A_in, format="csr"), np.concatenate(b_in)
    if fixed is not None and len(fixed):
        k = min(len(fixed), n)
        idx = np.arange(_K * k)
        blocks.append(sp.csr_matrix((np.ones(len(idx)), (np.arange(len(idx)), idx)), shape=(len(idx), nv)))
        rhs.append(np.asarray(fixed, dtype=np.float64)[:k].reshape(-1) * D[:len(idx)])
        cones.append(clarabel.ZeroConeT(len(idx)))
        # the held frames need no bounds of their own: within the solver's tolerance they can miss them
        frame = np.concatenate([np.repeat(np.arange(n), G.shape[1]), np.tile(np.arange(n), 4)])
        A_ineq, b_ineq = A_ineq[frame >= k], b_ineq[frame >= k]
    blocks.append(A_ineq)
    rhs.append(b_ineq)
    cones.append(clarabel.NonnegativeConeT(A_ineq.shape[0]))
    A = sp.vstack(blocks, format="csc")
    b = np.concatenate(rhs)
    Pu = sp.triu(P, format="csc")
    cost = max(float(zoom_cost), LEAST_COST)
    # zoom 1/a ~ 2 - a about a = 1, in percent: its price is linear in a.  A percent of zoom is priced at
    # `cost` times the shake left (the adjustment's, over a floor): a share of it, not an absolute amount, so
    # that a clip with little shake keeps it as well out as one with much.  This minimises
    # log(shake + floor) + cost * zoom by majorisation: each round prices the zoom at the last round's shake.
    left, x = 0.0, None
    for _ in range(PRICE_ROUNDS):
        q = np.zeros(nv)
        q[0:_K * n:_K] = -cost * (left + FLOOR ** 2) * pct
        x = _solve(Pu, q, A, b, cones)
        if x is None:
            log.warning("fit border: the program over %d frames did not solve", n)
            return None
        now = float(x @ (energy @ x)) / (2.0 * n)
        done = abs(now - left) <= PRICE_TOLERANCE * (left + FLOOR ** 2)
        left = now
        if done:
            break
    u = x[:_K * n].reshape(n, _K) / D.reshape(n, _K)
    u[:, 0] = np.clip(u[:, 0], low, high)
    return u


def _scale_bounds(W: np.ndarray, max_zoom: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the range of the adjustment's scale ``a``: the output's magnification (the correction's own
    scale over ``a``) at most ``max_zoom``, and at least 1 (or the correction's own, where that is less)."""
    from .warp import linear_scale

    s = linear_scale(W)
    return s / max_zoom, np.maximum(s, 1.0)


def _safe(W: np.ndarray, u: np.ndarray, size, max_zoom: float) -> tuple[np.ndarray, np.ndarray]:
    """Corrections and magnifications of adjustments ``u``, each frame made border-free by a last touch of zoom.

    The program's answer is inside the frame to its tolerance; a frame that
    still leaves a sliver is zoomed just enough about its centre (never above
    ``max_zoom``; the warp replicates the edge beyond that).
    """
    from .warp import linear_scale, required_zoom, zoom_matrix

    out = _apply(W, u, size)
    scale = linear_scale(out)
    extra = np.clip(required_zoom(out, size), 1.0, None)
    extra = np.where(np.isfinite(extra), extra, 1.0)
    extra = np.minimum(extra, np.maximum(max_zoom / scale, 1.0))
    if np.any(extra > 1.0):
        out = np.stack([zoom_matrix(e, size) @ m if e > 1.0 else m for e, m in zip(extra, out)])
    return out, scale * extra


@BORDERS.register("fit")
@dataclass(frozen=True)
class FitBorder(BorderPolicy):
    """No border, the zoom and the path chosen together (the default policy).

    ``zoom_cost`` says how much each percent of wider view is worth, as a
    share of the shake left (0: the least zoom that adds no shake; 0.1, the
    default: a percent of zoom must remove a tenth of it; larger: less zoom,
    the path bent into the frame instead), never above ``max_zoom``.  See
    :mod:`steadyframe.fit_frame`.
    """

    zoom_cost: float = 0.1
    window: int = 300
    overlap: int = 60

    name: ClassVar[str] = "fit"
    warp_mode: ClassVar[str] = "replicate"  # a safety net against sub-pixel slivers

    @property
    def time_scale(self) -> float:
        """Sigma (frames) of what counts as slow in the adjustment: that of the lightly smoothed path, a
        quarter of the radius (:func:`steadyframe.engine.weak_radius`)."""
        return max(1.0, self.radius / 4.0)

    @property
    def seam(self) -> int:
        """Frames of the previous window (or of the frames already committed) held fixed at the start of the next
        program: the reach of the slow part that the shake is measured against."""
        return max(SEAM, int(np.ceil(2.0 * self.time_scale)))

    @property
    def lag(self) -> int:  # type: ignore[override]
        """Future corrections the stream waits for when it may (six times the radius: a pipe read once holds as many
        frames as with ``adaptive``); the plan looks a window ahead."""
        return 6 * max(1, self.radius)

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
                             window=self.window, overlap=self.overlap, seam=self.seam)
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
        seam = max(0, last - self._p.seam)
        self._fixed = u[seam:last]
        for _ in range(seam):
            self._W.popleft()
        self._base += seam
