"""Shared machinery of the camera-path smoothers.

A camera path is an ``(N, D)`` float64 array; row ``i`` holds the parameters of
the cumulative camera transform of frame ``i`` (for instance ``tx, ty, angle,
log-scale``).  Columns are smoothed independently.  A 1-D ``(N,)`` path is
accepted and returned 1-D.

Every smoother offers three ways to run:

* :meth:`Smoother.smooth` -- offline, the whole path is known;
* :meth:`Smoother.causal` -- ``out[t]`` depends only on ``path[:t + lookahead + 1]``;
* :meth:`Smoother.stream` -- the same result sample by sample, with memory
  bounded by the smoother's window (never by the clip length).

``causal`` is *defined* as running the stream over the path, so the two agree
bit for bit.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from .._registry import Registry
from ..types import OptionError

__all__ = ["SMOOTHERS", "Smoother", "SmootherStream", "WindowStream", "as_path"]

SMOOTHERS: Registry = Registry("smoother")

Output = list  # list[tuple[int, np.ndarray]]


def as_path(path) -> tuple[np.ndarray, bool]:
    """``(N, D)`` float64 copy-free view of ``path`` and whether it was 1-D."""
    arr = np.asarray(path, dtype=np.float64)
    flat = arr.ndim == 1
    if flat:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise ValueError(f"a camera path must be (N, D) or (N,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("camera path contains NaN or infinite values")
    return arr, flat


def _check_lookahead(lookahead) -> int:
    if isinstance(lookahead, bool) or not isinstance(lookahead, (int, np.integer)) or lookahead < 0:
        raise OptionError(f"lookahead must be an int >= 0 (or None for offline), got {lookahead!r}")
    return int(lookahead)


class SmootherStream:
    """Sample-by-sample smoothing with a fixed lookahead.

    :meth:`push` takes the next raw sample ``(D,)`` and returns zero or more
    ``(index, smoothed (D,))`` pairs in index order; the output of index ``t``
    comes out when sample ``t + lookahead`` is pushed.  :meth:`flush` returns the
    remaining tail once the clip has ended; the stream is closed afterwards.
    """

    def __init__(self, lookahead: int):
        self.lookahead = _check_lookahead(lookahead)
        self.n_pushed = 0
        self.dim: int | None = None
        self._closed = False

    def _accept(self, p) -> np.ndarray:
        if self._closed:
            raise RuntimeError("push() after flush(): the stream is closed")
        v = np.asarray(p, dtype=np.float64).reshape(-1)
        if self.dim is None:
            self.dim = v.shape[0]
        elif v.shape[0] != self.dim:
            raise ValueError(f"sample has {v.shape[0]} values, stream started with {self.dim}")
        if not np.all(np.isfinite(v)):
            raise ValueError("camera path sample contains NaN or infinite values")
        return v

    def push(self, p) -> Output:  # pragma: no cover - abstract
        raise NotImplementedError

    def flush(self) -> Output:  # pragma: no cover - abstract
        raise NotImplementedError


class WindowStream(SmootherStream):
    """Stream for window smoothers: ``out[t] = fn(path[t-back : t+fwd+1], t - start)``.

    The window is clipped to the samples that exist (``[0, N-1]``); ``fn``
    receives the clipped window ``(k, D)`` and the position of ``t`` inside it.
    Output ``t`` is emitted when sample ``t + lookahead`` arrives (``fwd`` may be
    smaller than the lookahead; it may not be larger).
    """

    def __init__(self, fn: Callable[[np.ndarray, int], np.ndarray], back: int, fwd: int, lookahead: int):
        super().__init__(lookahead)
        if fwd > self.lookahead:
            raise ValueError("window reaches beyond the lookahead")
        self._fn = fn
        self._back = int(back)
        self._fwd = int(fwd)
        self._buf: deque = deque(maxlen=self._back + self.lookahead + 1)

    def _emit(self, t: int, last: int) -> tuple[int, np.ndarray]:
        # buffer holds indices [last - len + 1, last]
        first = last - len(self._buf) + 1
        lo = max(0, t - self._back)
        hi = min(last, t + self._fwd)
        win = np.array([self._buf[i - first] for i in range(lo, hi + 1)])
        return t, self._fn(win, t - lo)

    def push(self, p) -> Output:
        v = self._accept(p)
        self._buf.append(v)
        n = self.n_pushed
        self.n_pushed += 1
        t = n - self.lookahead
        return [self._emit(t, n)] if t >= 0 else []

    def flush(self) -> Output:
        if self._closed:
            return []
        self._closed = True
        last = self.n_pushed - 1
        start = max(0, self.n_pushed - self.lookahead)
        return [self._emit(t, last) for t in range(start, self.n_pushed)]


class _IdentityStream(SmootherStream):
    """``out[t] = path[t]``, delayed by the lookahead."""

    def __init__(self, lookahead: int):
        super().__init__(lookahead)
        self._buf: deque = deque()

    def push(self, p) -> Output:
        self._buf.append((self.n_pushed, self._accept(p).copy()))
        self.n_pushed += 1
        return [self._buf.popleft()] if len(self._buf) > self.lookahead else []

    def flush(self) -> Output:
        self._closed = True
        out = list(self._buf)
        self._buf.clear()
        return out


@dataclass(frozen=True)
class Smoother:
    """Base class: settings are frozen at construction.

    Attributes
    ----------
    radius : int
        Strength in frames; ``0`` is identity smoothing (for every smoother but
        ``lock``).
    """

    radius: int = 15

    name: ClassVar[str] = ""
    #: True when the smoother needs the whole clip (``causal``/``stream`` with
    #: a finite lookahead raise :class:`OptionError`).
    requires_offline: ClassVar[bool] = False

    def __post_init__(self):
        r = self.radius
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not 0 <= r <= 10_000:
            raise OptionError(f"smoothing radius must be an int 0..10000 frames, got {r!r}")
        object.__setattr__(self, "radius", int(r))

    # -- properties -------------------------------------------------------
    @property
    def lag(self) -> int | None:
        """Future frames the offline result at frame ``t`` depends on.

        ``causal(path, lookahead)`` equals ``smooth(path)`` once
        ``lookahead >= lag`` (up to floating-point rounding).  ``None`` means
        unbounded (recursive or global smoothers: ``kalman``, ``l1``); their
        influence decays but never reaches exactly zero.
        """
        return self.radius

    # -- API --------------------------------------------------------------
    def smooth(self, path) -> np.ndarray:
        """Offline smoothing of the whole path; same shape as ``path``."""
        arr, flat = as_path(path)
        out = arr.copy() if (arr.shape[0] == 0 or (self.radius == 0 and self._identity_at_zero)) \
            else self._smooth(arr)
        return out.reshape(-1) if flat else out

    def causal(self, path, lookahead: int | None) -> np.ndarray:
        """Smoothing where ``out[t]`` only uses ``path[:t + lookahead + 1]``.

        ``lookahead=None`` means offline and returns :meth:`smooth`.  Computed by
        running :meth:`stream`, so it equals the streamed result exactly.
        """
        if lookahead is None:
            return self.smooth(path)
        arr, flat = as_path(path)
        out = np.empty_like(arr)
        st = self.stream(lookahead)
        for row in arr:
            for i, v in st.push(row):
                out[i] = v
        for i, v in st.flush():
            out[i] = v
        return out.reshape(-1) if flat else out

    def stream(self, lookahead: int) -> SmootherStream:
        """A :class:`SmootherStream` with the given lookahead (frames)."""
        lookahead = _check_lookahead(lookahead)
        if self.radius == 0 and self._identity_at_zero:
            return _IdentityStream(lookahead)
        return self._stream(lookahead)

    # -- to implement -----------------------------------------------------
    _identity_at_zero: ClassVar[bool] = True

    def _smooth(self, path: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _stream(self, lookahead: int) -> SmootherStream:  # pragma: no cover - abstract
        raise NotImplementedError
