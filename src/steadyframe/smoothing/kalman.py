"""Constant-velocity linear Kalman filter per path column (seeds 000 and 003).

Model, per column (one frame is one time step)::

    x_t = [position, velocity],   x_t = A x_{t-1} + w,   z_t = H x_t + v
    A = [[1, 1], [0, 1]],  H = [1, 0],
    Q = q [[1/3, 1/2], [1/2, 1]]  (white-noise acceleration),  R = 1.

Only the ratio ``q / R`` shapes the result, so the same gains serve every
column whatever its unit (pixels, radians, log-scale); the gain sequence does
not depend on the data at all.  ``q`` comes from the radius::

    q = 18.55 / radius**4

which puts the offline smoother's half-power frequency where the Gaussian
smoother of the same radius (sigma = radius / 2) has it: the steady-state RTS
smoother of this model is a cubic smoothing spline with response
``1 / (1 + w**4 / q)``.  A larger radius gives a smoother path.

* ``smooth`` -- forward filter, then a Rauch-Tung-Striebel backward pass.
* ``causal`` / ``stream`` with ``lookahead=L`` -- fixed-lag RTS smoother: the
  estimate of frame ``t`` given frames ``0 .. t + L`` (``L = 0`` is the plain
  forward filter, which follows a pan with no steady-state lag).

The filter starts at ``x_0 = [z_0, 0]`` with covariance ``diag(R, 1e4 R)``
(velocity effectively unknown).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ._base import SMOOTHERS, Smoother, SmootherStream

__all__ = ["KalmanSmoother", "process_noise"]

_V0 = 1e4  # initial velocity variance, in units of R


def process_noise(radius: int) -> float:
    """``q / R`` used for a radius (see module docstring)."""
    return 18.55 / float(radius) ** 4


class _Core:
    """Covariance recursion (data independent) of the 2-state model."""

    def __init__(self, q: float):
        self.q = q

    def predict(self, P: np.ndarray) -> np.ndarray:
        a, b, c = P[0, 0], P[0, 1], P[1, 1]
        q = self.q
        return np.array([[a + 2 * b + c + q / 3, b + c + q / 2],
                         [b + c + q / 2, c + q]])

    @staticmethod
    def update(Pp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = Pp[0, 0] + 1.0
        K = Pp[:, 0] / s
        P = Pp - np.outer(K, Pp[0])
        P = 0.5 * (P + P.T)
        return K, P

    @staticmethod
    def gain_back(P: np.ndarray, Pp_next: np.ndarray) -> np.ndarray:
        """RTS gain ``C = P A^T Pp_next^-1``."""
        PAt = np.array([[P[0, 0] + P[0, 1], P[0, 1]],
                        [P[1, 0] + P[1, 1], P[1, 1]]])
        return PAt @ np.linalg.inv(Pp_next)


def _initial(z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros((2, z0.shape[0]))
    x[0] = z0
    return x, np.diag([1.0, _V0])


def _predict_mean(x: np.ndarray) -> np.ndarray:
    return np.stack([x[0] + x[1], x[1]])


class _KalmanStream(SmootherStream):
    """Forward filter plus a fixed-lag RTS pass over the last ``lookahead`` frames."""

    def __init__(self, q: float, lookahead: int):
        super().__init__(lookahead)
        self._core = _Core(q)
        # entries k: [xf_k, xp_k, C_k]; C_k is filled when k+1 arrives
        self._buf: deque = deque(maxlen=self.lookahead + 1)
        self._P: np.ndarray | None = None

    def _backward(self) -> list[np.ndarray]:
        """RTS-smoothed positions of every buffered frame, oldest first."""
        buf = self._buf
        xs = buf[-1][0]
        res = [xs[0]]
        for k in range(len(buf) - 2, -1, -1):
            xf, _, C = buf[k]
            xs = xf + C @ (xs - buf[k + 1][1])
            res.append(xs[0])
        res.reverse()
        return res

    def push(self, p):
        z = self._accept(p)
        n = self.n_pushed
        self.n_pushed += 1
        if n == 0:
            x, P = _initial(z)
            xp = x
        else:
            core = self._core
            Pp = core.predict(self._P)
            K, P = core.update(Pp)
            prev = self._buf[-1]
            prev[2] = core.gain_back(self._P, Pp)
            xp = _predict_mean(prev[0])
            x = xp + np.outer(K, z - xp[0])
        self._P = P
        self._buf.append([x, xp, None])
        t = n - self.lookahead
        if t < 0:
            return []
        if self.lookahead == 0:
            return [(t, x[0].copy())]
        return [(t, self._backward()[0].copy())]

    def flush(self):
        if self._closed:
            return []
        self._closed = True
        start = max(0, self.n_pushed - self.lookahead)
        m = self.n_pushed - start
        if m == 0:
            return []
        vals = self._backward()[-m:]
        return [(start + i, v.copy()) for i, v in enumerate(vals)]


@SMOOTHERS.register("kalman")
class KalmanSmoother(Smoother):
    """Constant-velocity Kalman filter / RTS smoother; strength from the radius."""

    name = "kalman"

    @property
    def lag(self) -> None:
        return None

    @property
    def q(self) -> float:
        return process_noise(self.radius)

    def _smooth(self, path):
        n, d = path.shape
        core = _Core(self.q)
        xf = np.empty((n, 2, d))
        xp = np.empty((n, 2, d))
        C = np.empty((n, 2, 2))
        x, P = _initial(path[0])
        xf[0] = xp[0] = x
        for t in range(1, n):
            Pp = core.predict(P)
            K, Pn = core.update(Pp)
            C[t - 1] = core.gain_back(P, Pp)
            P = Pn
            xp[t] = _predict_mean(x)
            x = xp[t] + np.outer(K, path[t] - xp[t][0])
            xf[t] = x
        out = np.empty_like(path)
        xs = xf[-1]
        out[-1] = xs[0]
        for t in range(n - 2, -1, -1):
            xs = xf[t] + C[t] @ (xs - xp[t + 1])
            out[t] = xs[0]
        return out

    def _stream(self, lookahead):
        return _KalmanStream(self.q, lookahead)
