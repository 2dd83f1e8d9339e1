"""L1-optimal camera path inside a band around the raw path, per parameter (``l1-band``).

The objective of Grundmann, Kwatra and Essa, "Auto-directed video
stabilization with robust L1 optimal camera paths" (CVPR 2011), applied to
each column of the parameter path separately; the paper's own formulation,
under the crop constraint, is the ``l1`` smoother (:mod:`.l1`).

For each column ``c`` of the raw path the smoothed column ``p`` solves the
linear program::

    minimise   w1 * sum|D1 p| + w2 * sum|D2 p| + w3 * sum|D3 p|
    subject to |p_t - c_t| <= b      for every frame t

with ``D1, D2, D3`` the first, second and third forward differences and the
paper's weights ``w1, w2, w3 = 10, 1, 100``.  Minimising L1 norms of the
derivatives gives paths made of constant segments (a static camera), constant
velocity segments (a pan) and short smooth transitions -- what a camera
operator would shoot -- instead of the low-pass wobble of a Gaussian.

The program is degenerate: many paths share the optimal cost (every straight
line inside the tube costs the same), and a simplex vertex hugs the tube's
edge.  A small fidelity term ``0.05 * sum|p_t - c_t| / b`` breaks the tie
towards the path closest (in L1) to the raw one, which centres the segments
in the tube.

Bound ``b`` (per column, derived from the radius): the largest deviation of
the ``gaussian`` smoother of the same radius from the raw path, measured away
from the ``radius`` frames at each end (where the truncated kernel drags on a
pan).  So ``l1`` never needs more crop than ``gaussian`` with the same radius,
and ``radius = 0`` gives ``b = 0``, the raw path.  :meth:`L1BandSmoother.bounds`
returns the bounds used.

Long clips are solved in overlapping chunks of ``chunk`` frames (default 200,
``overlap`` 60)
with scipy's HiGHS solver: each chunk after the first starts 3 frames before
the previous chunk's kept part and those 3 frames are fixed to the previous
solution, so ``D1..D3`` stay continuous across the seam; the last ``overlap``
frames of a chunk (not the clip's last chunk) are discarded and re-solved by
the next one.  Cost is linear in the clip length (about 0.2-0.3 ms per frame
and column on a laptop-class core); the seams cost under 0.1 % of the
objective against one unchunked program.

The program needs the whole clip: ``causal``/``stream`` with a finite
lookahead raise :class:`~steadyframe.types.OptionError` ("l1 smoother is
offline only"); ``causal(path, None)`` is ``smooth(path)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..types import OptionError
from ._base import SMOOTHERS, Smoother, as_path
from .gaussian import gaussian_weights, window_smooth

__all__ = ["L1BandSmoother", "l1_path"]

_W = (10.0, 1.0, 100.0)
#: weight of the tie-breaking fidelity term ``sum |p - c| / b`` (see docstring)
_W0 = 0.05


def _diff_matrix(n: int, order: int):
    import scipy.sparse as sp  # imported here: scipy.optimize is slow to import

    coef = {1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0], 3: [-1.0, 3.0, -3.0, 1.0]}[order]
    m = n - order
    return sp.diags(coef, list(range(order + 1)), shape=(m, n), format="csr")


def _solve_chunk(c: np.ndarray, fixed: np.ndarray | None, weights=_W) -> np.ndarray:
    """L1 path of one chunk, ``c`` normalised so that the tube is ``c +- 1``.

    Equality form (faster with HiGHS than the two-sided slack form): variables
    ``p`` (n), then ``u_k, v_k >= 0`` per order ``k = 0..3`` with
    ``D_k p - u_k + v_k = 0`` (``D_0 p = c`` for the fidelity term); cost
    ``w_k * (u_k + v_k)``.  ``fixed`` pins the
    first values of ``p`` (seam with the previous chunk).
    """
    import scipy.sparse as sp  # imported here: scipy.optimize is slow to import
    from scipy.optimize import linprog

    n = c.shape[0]
    if n < 4:
        out = c.copy()
        if fixed is not None:
            out[:len(fixed)] = fixed[:n]
        return out
    ms = [n, n - 1, n - 2, n - 3]
    rows = []
    for k, m in enumerate(ms):
        row = [sp.eye(n, format="csr") if k == 0 else _diff_matrix(n, k)]
        for j, mj in enumerate(ms):
            if j == k:
                eye = sp.eye(m, format="csr")
                row += [-eye, eye]
            else:
                row.append(sp.csr_matrix((m, 2 * mj)))
        rows.append(sp.hstack(row, format="csr"))
    A = sp.vstack(rows, format="csc")
    rhs = np.concatenate([c, np.zeros(A.shape[0] - n)])
    cost = np.concatenate([np.zeros(n)] + [np.full(2 * m, w) for m, w in zip(ms, (_W0,) + tuple(weights))])
    nv = A.shape[1]
    lo = np.concatenate([c - 1.0, np.zeros(nv - n)])
    hi = np.concatenate([c + 1.0, np.full(nv - n, np.inf)])
    if fixed is not None:
        k = len(fixed)
        lo[:k] = hi[:k] = fixed
    res = linprog(cost, A_eq=A, b_eq=rhs,
                  bounds=np.column_stack([lo, hi]), method="highs")
    if res.status != 0 or res.x is None:
        warnings.warn(f"l1 smoother: linear program failed ({res.message}); "
                      "using the Gaussian path clipped to the bound", RuntimeWarning, stacklevel=3)
        g = window_smooth(c[:, None], gaussian_weights(5))[:, 0]
        if fixed is not None:
            g[:len(fixed)] = fixed
        return np.clip(g, c - 1.0, c + 1.0)
    return res.x[:n]


def l1_path(column: np.ndarray, bound: float, *, chunk: int = 200, overlap: int = 60,
            weights=_W) -> np.ndarray:
    """L1-optimal smoothing of one column within ``+- bound`` (chunked)."""
    c = np.asarray(column, dtype=np.float64)
    n = c.shape[0]
    if bound <= 0 or n < 4:
        return c.copy()
    mean = float(c.mean())
    z = (c - mean) / bound
    out = np.empty(n)
    s = 0          # chunk start
    keep_from = 0  # first index this chunk contributes
    fixed = None
    while True:
        e = min(n, s + chunk)
        x = _solve_chunk(z[s:e], fixed, weights)
        if e == n:
            out[keep_from:] = x[keep_from - s:]
            break
        keep_to = e - overlap
        out[keep_from:keep_to] = x[keep_from - s: keep_to - s]
        s = keep_to - 3
        keep_from = keep_to
        fixed = out[s:keep_to].copy()
    out = np.clip(out, z - 1.0, z + 1.0)
    return out * bound + mean


@dataclass(frozen=True)
class L1BandSmoother(Smoother):
    """L1-optimal (Grundmann 2011) offline path; see the module docstring."""

    chunk: int = 200
    overlap: int = 60

    name = "l1-band"
    requires_offline = True

    def __post_init__(self):
        super().__post_init__()
        if self.chunk < 50 or not 10 <= self.overlap <= self.chunk // 2:
            raise OptionError(f"l1 chunk must be >= 50 and overlap in 10..chunk/2, "
                              f"got chunk={self.chunk}, overlap={self.overlap}")

    @property
    def lag(self) -> None:
        return None

    def bounds(self, path) -> np.ndarray:
        """Per-column bound ``b`` (D,) that :meth:`smooth` uses for ``path``."""
        arr, _ = as_path(path)
        r = self.radius
        n = arr.shape[0]
        if r == 0 or n == 0:
            return np.zeros(arr.shape[1])
        dev = np.abs(window_smooth(arr, gaussian_weights(r)) - arr)
        inner = dev[r: n - r] if n > 2 * r + 1 else dev
        return inner.max(axis=0)

    def _smooth(self, path):
        b = self.bounds(path)
        out = np.empty_like(path)
        for j in range(path.shape[1]):
            out[:, j] = l1_path(path[:, j], float(b[j]), chunk=self.chunk, overlap=self.overlap)
        return out

    def causal(self, path, lookahead):
        if lookahead is None:
            return self.smooth(path)
        raise OptionError("l1-band smoother is offline only")

    def stream(self, lookahead):
        raise OptionError("l1-band smoother is offline only")


SMOOTHERS.register("l1-band")(L1BandSmoother)
