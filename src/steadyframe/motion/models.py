"""Parametric 2-D motion models (scikit-image style small objects).

Every model holds a 3x3 float64 homogeneous ``matrix`` mapping ``src`` points
(previous frame) onto ``dst`` points (current frame), acting on column vectors
``[x, y, 1]`` with points in x-y order (see :mod:`steadyframe.types`).

Each class has

* class attributes ``name``, ``min_samples`` (points of a minimal sample) and
  ``dof`` (free parameters);
* ``matrix`` (3x3 float64), ``__call__(pts)`` (maps ``(N, 2)`` points, returns
  float64), ``inverse`` (same class), ``residuals(src, dst)`` (Euclidean
  transfer error in pixels, ``inf`` where a homography sends a point to
  infinity);
* classmethod ``from_estimate(src, dst, weights=None)``: closed-form (weighted)
  least squares -- mean displacement for translation, 2-D Procrustes / Umeyama
  for rigid (no scale) and similarity, linear least squares for affine,
  normalized DLT (Hartley) for homography.  Degenerate or invalid input
  (too few points, coincident or collinear points, NaN, bad weights) gives a
  falsy :class:`FailedEstimation` carrying a reason; it never raises.

``MODELS`` maps the names ``translation``, ``rigid``, ``similarity``,
``affine``, ``homography`` to the classes.
"""

from __future__ import annotations

import math

import numpy as np

from .._registry import Registry

__all__ = [
    "FailedEstimation",
    "MotionModel",
    "Translation",
    "Rigid",
    "Similarity",
    "Affine",
    "Homography",
    "MODELS",
]

MODELS: Registry = Registry("motion model")

# Relative tolerance under which a spread / singular value counts as zero.
_DEGENERATE_RTOL = 1e-9


class FailedEstimation:
    """Falsy result of a failed estimation; ``reason`` says why."""

    __slots__ = ("reason",)

    def __init__(self, reason: str):
        self.reason = str(reason)

    def __bool__(self) -> bool:
        return False

    def __repr__(self) -> str:
        return f"FailedEstimation({self.reason!r})"


def _points(a) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2), np.float64)
    return arr.reshape(-1, 2)


def _prepare(cls, src, dst, weights):
    """Validated float64 (src, dst, w) or a FailedEstimation."""
    try:
        src = _points(src)
        dst = _points(dst)
    except (ValueError, TypeError) as exc:
        return FailedEstimation(f"bad point array: {exc}")
    if src.shape != dst.shape:
        return FailedEstimation(f"src {src.shape} and dst {dst.shape} differ")
    n = src.shape[0]
    if n < cls.min_samples:
        return FailedEstimation(f"too few points for {cls.name}: {n} < {cls.min_samples}")
    if not (np.isfinite(src).all() and np.isfinite(dst).all()):
        return FailedEstimation("non-finite points")
    if weights is None:
        w = np.ones(n, np.float64)
    else:
        try:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
        except (ValueError, TypeError) as exc:
            return FailedEstimation(f"bad weights: {exc}")
        if w.shape[0] != n:
            return FailedEstimation(f"{w.shape[0]} weights for {n} points")
        if not np.isfinite(w).all() or (w < 0).any():
            return FailedEstimation("weights must be finite and >= 0")
        if np.count_nonzero(w) < cls.min_samples:
            return FailedEstimation(f"too few points with positive weight for {cls.name}")
    sw = w.sum()
    if not sw > 0:
        return FailedEstimation("weights sum to zero")
    return src, dst, w / sw


def _centre(src, dst, w):
    ms = w @ src
    md = w @ dst
    return src - ms, dst - md, ms, md


def _coord_scale(*arrs) -> float:
    return 1.0 + max(float(np.abs(a).max()) if a.size else 0.0 for a in arrs)


def _spread_rank(pts_c: np.ndarray, w: np.ndarray, scale: float) -> int:
    """Numerical rank (0, 1, 2) of weighted centred points."""
    cov = (pts_c * w[:, None]).T @ pts_c
    ev = np.linalg.eigvalsh(cov)  # ascending
    tol = (_DEGENERATE_RTOL * scale) ** 2
    if ev[1] <= tol:
        return 0
    if ev[0] <= max(tol, 1e-12 * ev[1]):
        return 1
    return 2


class MotionModel:
    """Base of the motion models: a 3x3 matrix plus helpers."""

    name: str = ""
    min_samples: int = 0
    dof: int = 0

    def __init__(self, matrix=None):
        if matrix is None:
            matrix = np.eye(3)
        m = np.array(matrix, dtype=np.float64)
        if m.shape == (2, 3):
            m = np.vstack([m, [0.0, 0.0, 1.0]])
        if m.shape != (3, 3):
            raise ValueError(f"motion matrix must be 3x3 or 2x3, got {m.shape}")
        self._matrix = m

    # -- core --------------------------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        return self._matrix

    def __call__(self, pts) -> np.ndarray:
        p = _points(pts)
        m = self._matrix
        out = p @ m[:2, :2].T + m[:2, 2]
        return out

    def residuals(self, src, dst) -> np.ndarray:
        """Euclidean distance between ``self(src)`` and ``dst`` (pixels)."""
        d = self(src) - _points(dst)
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def inverse(self):
        return type(self)(matrix=np.linalg.inv(self._matrix))

    @classmethod
    def identity(cls):
        return cls(matrix=np.eye(3))

    @classmethod
    def from_estimate(cls, src, dst, weights=None):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        rows = "; ".join(" ".join(f"{v:.6g}" for v in r) for r in self._matrix)
        return f"{type(self).__name__}([{rows}])"


@MODELS.register("translation")
class Translation(MotionModel):
    """Pure shift ``(tx, ty)``."""

    name = "translation"
    min_samples = 1
    dof = 2

    def __init__(self, tx: float = 0.0, ty: float = 0.0, *, matrix=None):
        if matrix is not None:
            m = np.array(matrix, dtype=np.float64)
            if m.shape == (3, 3) and abs(m[2, 2]) > 0 and m[2, 2] != 1.0:
                m = m / m[2, 2]
            tx, ty = float(m[0, 2]), float(m[1, 2])
        super().__init__(np.array([[1.0, 0.0, tx], [0.0, 1.0, ty], [0.0, 0.0, 1.0]]))

    @property
    def params(self) -> tuple[float, float]:
        return float(self._matrix[0, 2]), float(self._matrix[1, 2])

    @property
    def inverse(self):
        tx, ty = self.params
        return Translation(-tx, -ty)

    @classmethod
    def from_estimate(cls, src, dst, weights=None):
        r = _prepare(cls, src, dst, weights)
        if isinstance(r, FailedEstimation):
            return r
        src, dst, w = r
        t = w @ (dst - src)
        return cls(float(t[0]), float(t[1]))


def _procrustes(cls, src, dst, weights, with_scale: bool):
    r = _prepare(cls, src, dst, weights)
    if isinstance(r, FailedEstimation):
        return r
    src, dst, w = r
    sc, dc, ms, md = _centre(src, dst, w)
    scale = _coord_scale(sc, dc)
    var_s = float(w @ (sc * sc).sum(axis=1))
    if var_s <= (_DEGENERATE_RTOL * scale) ** 2:
        return FailedEstimation("coincident source points")
    # 2-D Procrustes: a ~ s cos(theta), b ~ s sin(theta)
    num_a = float(w @ (sc[:, 0] * dc[:, 0] + sc[:, 1] * dc[:, 1]))
    num_b = float(w @ (sc[:, 0] * dc[:, 1] - sc[:, 1] * dc[:, 0]))
    if math.hypot(num_a, num_b) <= (_DEGENERATE_RTOL * scale) ** 2:
        return FailedEstimation("degenerate configuration (no rotation information)")
    if with_scale:
        a, b = num_a / var_s, num_b / var_s
    else:
        th = math.atan2(num_b, num_a)
        a, b = math.cos(th), math.sin(th)
    tx = md[0] - (a * ms[0] - b * ms[1])
    ty = md[1] - (b * ms[0] + a * ms[1])
    return a, b, float(tx), float(ty)


@MODELS.register("rigid")
class Rigid(MotionModel):
    """Rotation by ``theta`` (radians, about the origin) then shift ``(tx, ty)``.

    Always a true rotation + translation: a matrix given to the constructor is
    projected onto the nearest rotation (its scale is dropped).
    """

    name = "rigid"
    min_samples = 2
    dof = 3

    def __init__(self, tx: float = 0.0, ty: float = 0.0, theta: float = 0.0, *, matrix=None):
        if matrix is not None:
            m = np.array(matrix, dtype=np.float64)
            if m.shape == (3, 3) and abs(m[2, 2]) > 0 and m[2, 2] != 1.0:
                m = m / m[2, 2]
            theta = math.atan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1])
            tx, ty = float(m[0, 2]), float(m[1, 2])
        c, s = math.cos(theta), math.sin(theta)
        super().__init__(np.array([[c, -s, tx], [s, c, ty], [0.0, 0.0, 1.0]]))
        self._theta = float(theta)

    @property
    def params(self) -> tuple[float, float, float]:
        return float(self._matrix[0, 2]), float(self._matrix[1, 2]), self._theta

    @property
    def rotation(self) -> float:
        return self._theta

    @property
    def inverse(self):
        m = np.linalg.inv(self._matrix)
        return Rigid(float(m[0, 2]), float(m[1, 2]), -self._theta)

    @classmethod
    def from_estimate(cls, src, dst, weights=None):
        r = _procrustes(cls, src, dst, weights, with_scale=False)
        if isinstance(r, FailedEstimation):
            return r
        a, b, tx, ty = r
        return cls(tx, ty, math.atan2(b, a))


@MODELS.register("similarity")
class Similarity(MotionModel):
    """4 parameters: ``[[a, -b, tx], [b, a, ty]]`` (scale ``hypot(a, b)``)."""

    name = "similarity"
    min_samples = 2
    dof = 4

    def __init__(self, a: float = 1.0, b: float = 0.0, tx: float = 0.0, ty: float = 0.0, *,
                 matrix=None):
        if matrix is not None:
            m = np.array(matrix, dtype=np.float64)
            if m.shape == (3, 3) and abs(m[2, 2]) > 0 and m[2, 2] != 1.0:
                m = m / m[2, 2]
            a = 0.5 * (m[0, 0] + m[1, 1])
            b = 0.5 * (m[1, 0] - m[0, 1])
            tx, ty = m[0, 2], m[1, 2]
        super().__init__(np.array([[a, -b, tx], [b, a, ty], [0.0, 0.0, 1.0]], dtype=np.float64))

    @property
    def params(self) -> tuple[float, float, float, float]:
        m = self._matrix
        return float(m[0, 0]), float(m[1, 0]), float(m[0, 2]), float(m[1, 2])

    @property
    def scale(self) -> float:
        return float(math.hypot(self._matrix[0, 0], self._matrix[1, 0]))

    @property
    def rotation(self) -> float:
        return float(math.atan2(self._matrix[1, 0], self._matrix[0, 0]))

    @classmethod
    def from_estimate(cls, src, dst, weights=None):
        r = _procrustes(cls, src, dst, weights, with_scale=True)
        if isinstance(r, FailedEstimation):
            return r
        return cls(*r)


@MODELS.register("affine")
class Affine(MotionModel):
    """General 6-parameter affine map."""

    name = "affine"
    min_samples = 3
    dof = 6

    def __init__(self, matrix=None):
        super().__init__(matrix)
        m = self._matrix
        if m[2, 2] != 0 and m[2, 2] != 1.0:
            m /= m[2, 2]
        m[2] = (0.0, 0.0, 1.0)

    @classmethod
    def from_estimate(cls, src, dst, weights=None):
        r = _prepare(cls, src, dst, weights)
        if isinstance(r, FailedEstimation):
            return r
        src, dst, w = r
        sc, dc, ms, md = _centre(src, dst, w)
        scale = _coord_scale(sc, dc)
        rank = _spread_rank(sc, w, scale)
        if rank == 0:
            return FailedEstimation("coincident source points")
        if rank == 1:
            return FailedEstimation("collinear source points")
        scw = sc * w[:, None]
        S = scw.T @ sc          # 2x2
        C = dc.T @ scw          # 2x2: sum w d s^T
        try:
            A = np.linalg.solve(S.T, C.T).T   # A S = C
        except np.linalg.LinAlgError:
            return FailedEstimation("singular normal equations")
        if not np.isfinite(A).all():
            return FailedEstimation("non-finite solution")
        det = float(np.linalg.det(A))
        if abs(det) <= 1e-12 * max(1.0, float(np.abs(A).max()) ** 2):
            return FailedEstimation("degenerate (singular) affine map")
        t = md - A @ ms
        m = np.eye(3)
        m[:2, :2] = A
        m[:2, 2] = t
        return cls(m)


def _hartley(pts: np.ndarray, w: np.ndarray):
    c = w @ pts
    d = float(w @ np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]))
    if not d > 0:
        return None
    s = math.sqrt(2.0) / d
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _has_collinear_triple(p: np.ndarray, tol: float) -> bool:
    n = p.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                u = p[j] - p[i]
                v = p[k] - p[i]
                cross = abs(u[0] * v[1] - u[1] * v[0])
                if cross <= tol * max(1e-300, math.hypot(*u) * math.hypot(*v)):
                    return True
    return False


@MODELS.register("homography")
class Homography(MotionModel):
    """Projective map (8 dof), normalized so that ``matrix[2, 2] == 1`` when possible."""

    name = "homography"
    min_samples = 4
    dof = 8

    def __init__(self, matrix=None):
        super().__init__(matrix)
        m = self._matrix
        if abs(m[2, 2]) > 1e-12:
            m /= m[2, 2]

    def __call__(self, pts) -> np.ndarray:
        p = _points(pts)
        m = self._matrix
        xy = p @ m[:2, :2].T + m[:2, 2]
        z = p @ m[2, :2] + m[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = xy / z[:, None]
        out[np.abs(z) < 1e-12] = np.inf
        return out

    def residuals(self, src, dst) -> np.ndarray:
        d = self(src) - _points(dst)
        r = np.hypot(d[:, 0], d[:, 1])
        r[~np.isfinite(r)] = np.inf
        return r

    @classmethod
    def from_estimate(cls, src, dst, weights=None):
        r = _prepare(cls, src, dst, weights)
        if isinstance(r, FailedEstimation):
            return r
        src, dst, w = r
        keep = w > 0
        if not keep.all():
            src, dst, w = src[keep], dst[keep], w[keep] / w[keep].sum()
        n = src.shape[0]
        scale = _coord_scale(src - w @ src, dst - w @ dst)
        for pts, what in ((src, "source"), (dst, "destination")):
            rank = _spread_rank(pts - w @ pts, w, scale)
            if rank < 2:
                return FailedEstimation(f"{'coincident' if rank == 0 else 'collinear'} {what} points")
        Ts, Td = _hartley(src, w), _hartley(dst, w)
        if Ts is None or Td is None:
            return FailedEstimation("coincident points")
        ps = src @ Ts[:2, :2].T + Ts[:2, 2]
        pd = dst @ Td[:2, :2].T + Td[:2, 2]
        if n == 4 and (_has_collinear_triple(ps, 1e-6) or _has_collinear_triple(pd, 1e-6)):
            return FailedEstimation("three collinear points in a minimal sample")
        x, y = ps[:, 0], ps[:, 1]
        u, v = pd[:, 0], pd[:, 1]
        z0, o = np.zeros(n), np.ones(n)
        r1 = np.stack([x, y, o, z0, z0, z0, -u * x, -u * y, -u], axis=1)
        r2 = np.stack([z0, z0, z0, x, y, o, -v * x, -v * y, -v], axis=1)
        sw = np.sqrt(w * n)[:, None]
        A = np.vstack([r1 * sw, r2 * sw])
        if A.shape[0] > 9:
            # tall A: the null vector of the 9x9 normal matrix (formed with
            # einsum, no threaded BLAS -- OpenBLAS threading on tall-skinny
            # factorizations is erratic under load) is the DLT solution; with
            # Hartley normalization its precision is ample (~1e-13).
            N = np.einsum("ij,ik->jk", A, A)
            try:
                ev, vec = np.linalg.eigh(N)
            except np.linalg.LinAlgError:
                return FailedEstimation("eigen-decomposition did not converge")
            if ev[1] <= 1e-14 * ev[-1]:
                return FailedEstimation("degenerate configuration (DLT null space > 1)")
            h = vec[:, 0]
        else:
            try:
                _, sv, vt = np.linalg.svd(A, full_matrices=True)
            except np.linalg.LinAlgError:
                return FailedEstimation("SVD did not converge")
            if sv[7] <= 1e-9 * sv[0]:
                return FailedEstimation("degenerate configuration (DLT rank < 8)")
            h = vt[-1]
        Hn = h.reshape(3, 3)
        try:
            H = np.linalg.inv(Td) @ Hn @ Ts
        except np.linalg.LinAlgError:  # pragma: no cover - Td is always invertible
            return FailedEstimation("normalization failed")
        if abs(H[2, 2]) > 1e-12 * np.abs(H).max():
            H = H / H[2, 2]
        else:
            H = H / np.linalg.norm(H)
        if not np.isfinite(H).all():
            return FailedEstimation("non-finite homography")
        if abs(np.linalg.det(H)) <= 1e-12 * max(1.0, float(np.abs(H).max())) ** 3:
            return FailedEstimation("singular homography")
        return cls(H)
