"""Composing output frames: border policies and the renderer.

A :class:`BorderPolicy` decides how the part of the output that a correction
uncovers is dealt with: filled with a constant (``black``), by replicating or
mirroring the edge (``replicate``, ``reflect``), or hidden by zooming in
(``crop``: one zoom for the whole clip, the least that the path needs, the path
eased back where even that would show a border; ``adaptive``: a smooth zoom
that follows what each stretch of the smoothed path needs; ``fit``, the
default: the zoom and the path chosen together, the least zoom worth its
price, :mod:`steadyframe.fit_frame`).  Every policy is registered in
:data:`BORDERS` under its name and offers two ways to run:

* :meth:`BorderPolicy.plan` -- final corrections and zooms for a whole clip;
* :meth:`BorderPolicy.stream` -- the same decision frame by frame, for runs
  with a bounded lookahead (one pass, live).

``lag`` says how many future corrections ``plan`` looks at: ``0`` means
``stream`` gives exactly ``plan``'s result, ``None`` that the plan needs the
whole clip (the stream then keeps borders out as well as it can without it).

:class:`Renderer` warps a source frame by its correction, as I420 planes when
the frame carries them and the sink takes them, else as BGR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from ._registry import Registry
from .types import OptionError
from .warp import required_zoom, warp_frame, warp_i420, zoom_matrix

__all__ = ["BORDERS", "BorderPolicy", "ZoomStream", "Renderer", "make_border", "share_that_fits"]

BORDERS: Registry = Registry("border policy")


class ZoomStream:
    """Frame-by-frame decision of a policy, in frame order.

    :meth:`push` takes the next frame's correction (and weak correction) and
    returns the decisions ``(correction, zoom)`` that became final, of the
    earliest frames not returned yet; :meth:`flush` returns the rest at the
    end.  A stream of lag 0 answers every push with that frame's decision
    (:meth:`step`).
    """

    def step(self, correction: np.ndarray, weak: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        return correction, 1.0

    def push(self, correction: np.ndarray, weak: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
        return [self.step(correction, weak)]

    def flush(self) -> list[tuple[np.ndarray, float]]:
        return []


@dataclass(frozen=True)
class BorderPolicy:
    """Base class: how uncovered output pixels are handled.

    Attributes
    ----------
    size : (int, int)
        Frame size ``(width, height)``.
    max_zoom : float
        Largest zoom the policy may apply.
    radius : int
        Time scale in frames of zoom changes (the smoothing radius).
    """

    size: tuple[int, int]
    max_zoom: float = 1.5
    radius: int = 15

    name: ClassVar[str] = ""
    #: OpenCV border mode the warp uses: ``black``, ``replicate`` or ``reflect``.
    warp_mode: ClassVar[str] = "black"
    #: Future corrections :meth:`plan` depends on (None: the whole clip).
    lag: ClassVar[int | None] = 0

    @property
    def needs_whole_path(self) -> bool:
        """Whether the offline result needs every correction of the clip first."""
        return self.lag is None

    #: Wants a lightly smoothed path (``weak``) beside the smoothed one.
    uses_weak_path: ClassVar[bool] = False

    def plan(self, corrections: np.ndarray, weak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Final corrections (N, 3, 3), zoom included, and the zoom (N,) of a whole clip."""
        W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
        return W, np.ones(len(W))

    def stream(self, lookahead: int | None = None) -> ZoomStream:
        """A :class:`ZoomStream` deciding each correction's zoom as it comes.

        ``lookahead``: future corrections the stream may wait for.  With at
        least ``lag`` of them the stream gives exactly :meth:`plan`'s result;
        with fewer (or None) it decides with what it has.
        """
        return ZoomStream()

    def apply(self, corrections: np.ndarray, zooms) -> np.ndarray:
        """``zoom_matrix(zooms[i]) @ corrections[i]`` for every frame, (N, 3, 3)."""
        W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
        return np.stack([zoom_matrix(z, self.size) @ w for z, w in zip(np.broadcast_to(zooms, len(W)), W)]) \
            if len(W) else W


@BORDERS.register("black")
@dataclass(frozen=True)
class BlackBorder(BorderPolicy):
    """Uncovered pixels are black (video black for I420 output)."""

    name: ClassVar[str] = "black"
    warp_mode: ClassVar[str] = "black"


@BORDERS.register("replicate")
@dataclass(frozen=True)
class ReplicateBorder(BorderPolicy):
    """Uncovered pixels repeat the nearest edge pixel."""

    name: ClassVar[str] = "replicate"
    warp_mode: ClassVar[str] = "replicate"


@BORDERS.register("reflect")
@dataclass(frozen=True)
class ReflectBorder(BorderPolicy):
    """Uncovered pixels mirror the picture about its edge."""

    name: ClassVar[str] = "reflect"
    warp_mode: ClassVar[str] = "reflect"


# --- fitting a path into a crop -------------------------------------------------


def _blend(strong: np.ndarray, weak: np.ndarray, share, size) -> np.ndarray:
    """Corrections whose parameters are ``share`` of ``strong`` and ``1 - share`` of ``weak``."""
    from .trajectory import from_params, to_params

    a = np.broadcast_to(np.asarray(share, dtype=np.float64), (len(strong),))[:, None]
    return from_params(a * to_params(strong, size) + (1.0 - a) * to_params(weak, size), size)


def share_that_fits(strong: np.ndarray, weak: np.ndarray, zoom, size, *, steps: int = 12) -> np.ndarray:
    """Largest share ``a`` in [0, 1] of the ``strong`` path (the rest from ``weak``) whose frames a zoom covers (N,).

    ``weak`` is a lightly smoothed path, close to the camera's own: it removes
    the shake but needs little zoom.  The share is found by bisection, to
    within 2**-steps; 0 where even the weak path shows a border at ``zoom``.
    """
    from .trajectory import from_params, to_params

    Ws = np.asarray(strong, dtype=np.float64).reshape(-1, 3, 3)
    Ww = np.asarray(weak, dtype=np.float64).reshape(-1, 3, 3)
    z = np.broadcast_to(np.asarray(zoom, dtype=np.float64), (len(Ws),))
    full = required_zoom(Ws, size) <= z
    lo, hi = np.zeros(len(Ws)), np.ones(len(Ws))
    if np.all(full):
        return np.ones(len(Ws))
    Ps, Pw = to_params(Ws, size), to_params(Ww, size)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok = required_zoom(from_params(mid[:, None] * Ps + (1.0 - mid[:, None]) * Pw, size), size) <= z
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return np.where(full, 1.0, lo)


def _smooth_bound(values: np.ndarray, radius: int, *, below: bool) -> np.ndarray:
    """A smooth curve never above (``below``) or never below the per-frame values.

    Running minimum (maximum) over ``+- radius`` frames, then a Gaussian of
    sigma ``radius / 2`` truncated at ``+- radius``: every average it takes is
    of values no larger (smaller) than the frame's own.
    """
    from ._filters import correlate, running_extreme

    r = int(radius)
    if r <= 0 or len(values) < 2:
        return values.copy()
    run = running_extreme(values, r, below=below)
    k = np.arange(-r, r + 1, dtype=np.float64)
    wts = np.exp(-0.5 * (k / (r / 2.0)) ** 2)
    out = correlate(run, wts / wts.sum(), ends="nearest")
    return np.minimum(out, values) if below else np.maximum(out, values)


def within_cap(zoom, corrections: np.ndarray, max_zoom: float) -> tuple[np.ndarray, np.ndarray]:
    """What keeps the output's magnification within ``max_zoom`` where ``corrections`` (N, 3, 3) have a scale of
    their own: ``zoom`` (per frame) lowered where it would magnify them -- or any blend of them with no
    correction -- past the cap (never below 1), and the largest share (of the log-scale) of each correction
    that magnifies by at most the cap ((N,), (N,))."""
    from .warp import linear_scale

    scale = linear_scale(corrections)
    cap = np.maximum(float(max_zoom) / np.maximum(scale, 1.0), 1.0)
    log_s, limit = np.log(np.maximum(scale, 1e-9)), np.log(float(max_zoom))
    share = np.where(log_s > limit, limit / np.maximum(log_s, 1e-12), 1.0)
    return np.minimum(np.broadcast_to(np.asarray(zoom, dtype=np.float64), cap.shape), cap), share


class _FitStream(ZoomStream):
    """Bounded-lookahead form of :class:`CropBorder`/:class:`AdaptiveBorder`.

    The zoom rises at once to what the weak path needs (never above
    ``max_zoom``) and then holds (``ease`` None) or eases back out over about
    ``ease`` frames; the share of the strong path drops at once when a frame needs it
    and recovers over about ``radius / 2`` frames, and so does the share of
    the correction kept where even the weak path needs more than ``max_zoom``.
    """

    def __init__(self, policy: "CropBorder", *, ease: int | None):
        self._size = policy.size
        self._max = policy.max_zoom
        self._decay = 1.0 if ease is None else math.exp(-1.0 / max(1, ease))
        self._rise = 1.0 / policy.share_radius
        self._zoom = 1.0
        self._share = 1.0
        self._kept = 1.0

    def step(self, correction: np.ndarray, weak: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        Ws = np.asarray(correction, dtype=np.float64)[None]
        Ww = Ws if weak is None else np.asarray(weak, dtype=np.float64)[None]
        need = float(min(self._max, required_zoom(Ww, self._size)[0]))
        self._zoom = max(need, 1.0 + self._decay * (self._zoom - 1.0), 1.0)
        fits = float(share_that_fits(Ws, Ww, self._zoom, self._size)[0])
        self._share = min(fits, self._share + self._rise)
        out = _blend(Ws, Ww, self._share, self._size)
        capped, share = within_cap(self._zoom, out, self._max)
        zoom = float(capped[0])
        # where even the weak path needs more than max_zoom, ease towards no correction
        fits_all = required_zoom(out, self._size)[0] <= zoom
        kept = 1.0 if fits_all else float(share_that_fits(out, np.eye(3)[None], zoom, self._size)[0])
        kept = min(kept, float(share[0]))
        self._kept = min(kept, self._kept + self._rise)
        if self._kept < 1.0:
            out = _blend(out, np.eye(3)[None], self._kept, self._size)
        return zoom_matrix(zoom, self._size) @ out[0], zoom


@BORDERS.register("crop")
@dataclass(frozen=True)
class CropBorder(BorderPolicy):
    """No border in any frame, at one zoom for the whole clip: the least that the path needs.

    Two paths come in: the smoothed one, and a lightly smoothed one that
    removes the shake but follows the camera closely (``weak``).  The zoom is
    the least that covers every frame of the weak path (at most
    ``max_zoom``); each frame then takes the largest share of the smoothed
    path that the zoom still covers, the share varying smoothly over about
    ``radius / 2`` frames.  Where even the weak path needs more than
    ``max_zoom``, the correction itself is eased towards none, as much as that
    zoom needs (the shake shows there, a border does not).  So the output
    keeps as much of the field of view as the shake allows, is as steady as
    the smoother makes it wherever that fits, and never shows a border.
    ``max_zoom`` bounds the output's magnification: where the smoothed path's
    own scale magnifies a frame, the zoom is lowered by as much (and the
    correction eased towards none where that scale alone is past the cap).
    """

    name: ClassVar[str] = "crop"
    warp_mode: ClassVar[str] = "replicate"  # a safety net against sub-pixel slivers
    lag: ClassVar[int | None] = None
    #: Wants the lightly smoothed path beside the smoothed one.
    uses_weak_path: ClassVar[bool] = True

    def _zoom_plan(self, strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
        need = min(float(np.max(required_zoom(weak, self.size), initial=1.0)),
                   float(np.max(required_zoom(strong, self.size), initial=1.0)))
        return np.full(len(weak), float(np.clip(need, 1.0, self.max_zoom)))

    def plan(self, corrections: np.ndarray, weak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        W = np.asarray(corrections, dtype=np.float64).reshape(-1, 3, 3)
        if len(W) == 0:
            return W, np.zeros(0)
        Ww = W if weak is None else np.asarray(weak, dtype=np.float64).reshape(-1, 3, 3)
        zoom = self._zoom_plan(W, Ww)
        share = self._bound(self._fits(W, Ww, zoom))
        out = _blend(W, Ww, share, self.size)
        zoom, scaled = within_cap(zoom, out, self.max_zoom)  # what the path's own scale magnifies, the zoom need not
        # where even the weak path needs more than max_zoom: ease the correction towards none
        kept = self._bound(self._kept_fits(out, zoom, scaled))
        return self._final(out, kept, zoom), zoom

    # the steps of ``plan``, shared with the stream that reproduces it
    def _fits(self, strong: np.ndarray, weak: np.ndarray | None, zoom) -> np.ndarray:
        """Per frame: the largest share of ``strong`` (the rest ``weak``, or no correction) that ``zoom`` covers."""
        if weak is None:
            weak = np.broadcast_to(np.eye(3), strong.shape)
        return share_that_fits(strong, weak, zoom, self.size)

    def _kept_fits(self, out: np.ndarray, zoom, scaled: np.ndarray) -> np.ndarray:
        """Per frame: the largest share of ``out`` (the rest no correction) that ``zoom`` covers, at most
        ``scaled`` (the share within the cap, :func:`within_cap`)."""
        return np.minimum(self._fits(out, None, zoom), scaled)

    def _bound(self, shares: np.ndarray) -> np.ndarray:
        """Shares made smooth over ``share_radius`` frames, never above the per-frame ones."""
        return _smooth_bound(shares, self.share_radius, below=True)

    def _final(self, out: np.ndarray, kept: np.ndarray, zoom) -> np.ndarray:
        return self.apply(_blend(out, np.broadcast_to(np.eye(3), out.shape), kept, self.size), zoom)

    @property
    def share_radius(self) -> int:
        """Frames over which the share of the smoothed path changes: half the radius."""
        return max(1, self.radius // 2)

    def stream(self, lookahead: int | None = None) -> ZoomStream:
        return _FitStream(self, ease=None)


@BORDERS.register("adaptive")
@dataclass(frozen=True)
class AdaptiveBorder(CropBorder):
    """As ``crop``, with a zoom that follows what each stretch of the path needs.

    The zoom is a smooth curve above what the smoothed path needs (running
    maximum over ``+- zoom_radius`` frames, Gaussian-smoothed), at most
    ``max_zoom``; the smoothed path gives way to the weak one, then to no
    correction, only where that cap binds.  The zoom changes over twice the
    path's radius, an octave below the shake the smoother removes, so that
    its rise and fall around a jolt do not put back motion the smoother took
    out.  Each frame's decision depends on the next :attr:`lag` corrections
    only, so a stream given that lookahead reproduces :meth:`plan` exactly;
    with less, see :meth:`stream`.
    """

    name: ClassVar[str] = "adaptive"

    @property
    def zoom_radius(self) -> int:
        """Frames over which the zoom rises ahead of a need and eases back after it: twice the radius."""
        return 2 * max(1, self.radius)

    @property
    def lag(self) -> int:  # type: ignore[override]
        """Future corrections a frame's decision depends on: ``2 zoom_radius``
        for the zoom, ``2 share_radius`` for the share, ``2 share_radius`` for
        the easing towards no correction."""
        return 2 * self.zoom_radius + 4 * self.share_radius

    def _need(self, corrections: np.ndarray) -> np.ndarray:
        return np.clip(required_zoom(corrections, self.size), 1.0, self.max_zoom)

    def _zoom_from_need(self, need: np.ndarray) -> np.ndarray:
        return np.minimum(_smooth_bound(need, self.zoom_radius, below=False), self.max_zoom)

    def _zoom_plan(self, strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
        return self._zoom_from_need(self._need(strong))

    def stream(self, lookahead: int | None = None) -> ZoomStream:
        """The plan as corrections arrive, ``lookahead`` frames late at most.

        A lookahead shorter than :attr:`lag` gets the plan of the same policy
        with the radius that fits it (its zoom rises and eases back over fewer
        frames); one too short even for that, the per-frame rule.
        """
        if lookahead is None:
            return _FitStream(self, ease=self.zoom_radius)
        policy = self
        while policy.lag > lookahead and policy.radius > 1:
            policy = replace(policy, radius=policy.radius - 1)
        if policy.lag > lookahead:
            return _FitStream(self, ease=self.zoom_radius)
        return _PlanStream(policy, batch=min(lookahead - policy.lag, PLAN_BATCH))


#: Frames a plan stream may gather before it works them out together (when its lookahead allows).
PLAN_BATCH = 16


class _PlanStream(ZoomStream):
    """:class:`AdaptiveBorder`'s plan computed as the corrections arrive: the same result, ``lag`` frames late.

    Each step of the plan is a per-frame function or a smooth bound over
    ``+- 2 r`` frames, so its value at a frame is final once ``2 r`` later
    inputs exist; each is computed once per frame, on a window wide enough
    that the window's own ends do not reach the frames it finalises.  With
    ``batch > 1`` the work waits until that many frames can be decided at
    once (each frame then at most ``lag + batch - 1`` frames late).
    """

    def __init__(self, policy: AdaptiveBorder, batch: int = 1):
        self._p = policy
        self._batch = max(1, int(batch))
        self._reach_zoom = 2 * policy.zoom_radius
        self._reach_share = 2 * policy.share_radius
        self._base = 0  # absolute index of the first entry kept in the series
        self._s: dict[str, list] = {k: [] for k in ("W", "Ww", "need", "zoom", "fits", "out", "fits_out")}
        self._n = 0       # corrections received
        self._zd = 0      # zoom (and fits) final for frames < _zd
        self._sd = 0      # share (and out, fits_out) final for frames < _sd
        self._done = 0    # frames returned

    def _get(self, key: str, a: int, b: int) -> np.ndarray:
        return np.asarray(self._s[key][a - self._base:b - self._base])

    @staticmethod
    def _window(lo: int, hi: int, reach: int, avail: int, final: bool) -> tuple[int, int]:
        return max(0, lo - reach), (avail if final else min(avail, hi + reach))

    def push(self, correction: np.ndarray, weak: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
        W = np.asarray(correction, dtype=np.float64).reshape(3, 3)
        Ww = W if weak is None else np.asarray(weak, dtype=np.float64).reshape(3, 3)
        self._s["W"].append(W)
        self._s["Ww"].append(Ww)
        self._n += 1
        if self._n - self._p.lag - self._done < self._batch:
            return []
        return self._advance(final=False)

    def flush(self) -> list[tuple[np.ndarray, float]]:
        return self._advance(final=True)

    def _advance(self, final: bool) -> list[tuple[np.ndarray, float]]:
        p, s = self._p, self._s
        nd = self._base + len(s["need"])
        if nd < self._n:
            s["need"].extend(p._need(self._get("W", nd, self._n)))
        # zoom: a smooth bound over +- radius of the need; then the share of the strong path that fits
        hi = self._n if final else self._n - self._reach_zoom
        if hi > self._zd:
            lo = self._zd
            a, b = self._window(lo, hi, self._reach_zoom, self._n, final)
            zoom = p._zoom_from_need(self._get("need", a, b))[lo - a:hi - a]
            s["zoom"].extend(zoom)
            s["fits"].extend(p._fits(self._get("W", lo, hi), self._get("Ww", lo, hi), zoom))
            self._zd = hi
        # share: a smooth bound of the fits; then how much of the blended correction that zoom covers
        hi = self._zd if final else self._zd - self._reach_share
        if hi > self._sd:
            lo = self._sd
            a, b = self._window(lo, hi, self._reach_share, self._zd, final)
            share = p._bound(self._get("fits", a, b))[lo - a:hi - a]
            out = _blend(self._get("W", lo, hi), self._get("Ww", lo, hi), share, p.size)
            zoom, scaled = within_cap(self._get("zoom", lo, hi), out, p.max_zoom)
            s["zoom"][lo - self._base:hi - self._base] = list(zoom)
            s["out"].extend(out)
            s["fits_out"].extend(p._kept_fits(out, zoom, scaled))
            self._sd = hi
        # kept share of the correction: a smooth bound of those; then the final corrections
        hi = self._sd if final else self._sd - self._reach_share
        ready: list[tuple[np.ndarray, float]] = []
        if hi > self._done:
            lo = self._done
            a, b = self._window(lo, hi, self._reach_share, self._sd, final)
            kept = p._bound(self._get("fits_out", a, b))[lo - a:hi - a]
            zoom = self._get("zoom", lo, hi)
            ready = list(zip(p._final(self._get("out", lo, hi), kept, zoom), (float(z) for z in zoom)))
            self._done = hi
        self._trim()
        return ready

    def _trim(self) -> None:
        """Forget what no future window reaches (memory stays bounded by the lag)."""
        keep_from = self._done - self._reach_share
        for key, first in (("W", self._sd), ("Ww", self._sd), ("need", self._zd - self._reach_zoom),
                           ("zoom", self._done), ("fits", self._sd - self._reach_share),
                           ("out", self._done), ("fits_out", keep_from)):
            keep_from = min(keep_from, first)
        drop = keep_from - self._base
        if drop >= 256:
            for v in self._s.values():
                del v[:drop]
            self._base += drop


@BORDERS.register("fill")
@dataclass(frozen=True)
class FillBorder(BorderPolicy):
    """The whole field of view, no zoom: uncovered pixels are filled from neighbouring frames.

    Each uncovered pixel takes the median of the nearest frames in time that
    cover it, warped by their known motion (:mod:`steadyframe.fill`): the
    median leaves no ghost of a moving object, the seam is feathered, and
    pixels no neighbour covers repeat the edge.  Offline the neighbours are
    up to ``neighbours`` frames on each side; live, the frames already shown.
    """

    neighbours: int = 15

    name: ClassVar[str] = "fill"
    warp_mode: ClassVar[str] = "black"
    #: The renderer composes the frame from its neighbours.
    fills: ClassVar[bool] = True


def make_border(name: str, size: tuple[int, int], *, max_zoom: float = 1.5, radius: int = 15,
                **settings) -> BorderPolicy:
    """The border policy registered as ``name`` for ``size`` frames (OptionError if unknown).

    ``settings`` (e.g. ``zoom_cost``) go to the policies that have them; the others ignore them.
    """
    from dataclasses import fields

    cls = BORDERS.get(name)
    own = {f.name for f in fields(cls)}
    extra = {k: v for k, v in settings.items() if k in own and v is not None}
    return cls(size=(int(size[0]), int(size[1])), max_zoom=float(max_zoom), radius=int(radius), **extra)


class Renderer:
    """Warps source frames by their corrections under one border policy.

    ``render`` takes a frame object (with ``image`` and optionally ``yuv``
    I420 planes, as :class:`steadyframe.io.Frame`) or a BGR array.
    """

    def __init__(self, policy: BorderPolicy, *, interpolation: str = "linear"):
        self.policy = policy
        self.interpolation = interpolation
        #: Filling policies: frames rendered, and the sum and largest fraction of each frame filled.
        self.fill_stats = {"frames": 0, "filled_sum": 0.0, "filled_max": 0.0, "unfilled_max": 0.0}
        self.mode = policy.warp_mode
        if self.mode not in ("black", "replicate", "reflect"):
            raise OptionError(f"border policy {policy.name!r} has no warp mode {self.mode!r}")

    def fill_summary(self) -> dict:
        """Percent of the frame filled from neighbours (mean, max) and left to edge replication (max)."""
        fs = self.fill_stats
        if not fs["frames"]:
            return {}
        return {"filled_pct_mean": round(100 * fs["filled_sum"] / fs["frames"], 2),
                "filled_pct_max": round(100 * fs["filled_max"], 2),
                "replicated_pct_max": round(100 * fs["unfilled_max"], 2)}

    @property
    def fills(self) -> bool:
        """Whether frames are composed from their neighbours (pass them to :meth:`render`)."""
        return bool(getattr(self.policy, "fills", False))

    def render(self, frame, correction: np.ndarray, *, planes: bool = False,
               neighbours=None) -> tuple[np.ndarray, bool]:
        """``(picture, is_planes)``: I420 planes when ``planes`` and the frame has them, else BGR.

        ``neighbours`` -- ``(image_j, matrix_j)`` pairs, nearest in time first,
        each matrix taking frame ``j``'s pixels to this output -- fill what the
        correction uncovers when the policy fills (the picture is then BGR).
        """
        kw = dict(interpolation=self.interpolation)
        if self.fills:
            from .fill import fill_uncovered

            img = frame if isinstance(frame, np.ndarray) else frame.image
            st: dict = {}
            out = fill_uncovered(img, correction, neighbours or [], stats=st, **kw)
            fs = self.fill_stats
            fs["frames"] += 1
            fs["filled_sum"] += st["uncovered"]
            fs["filled_max"] = max(fs["filled_max"], st["uncovered"])
            fs["unfilled_max"] = max(fs["unfilled_max"], st["unfilled"])
            return out, False
        if isinstance(frame, np.ndarray):
            return warp_frame(frame, correction, self.mode, **kw), False
        yuv = getattr(frame, "yuv", None)
        if planes and yuv is not None:
            return warp_i420(yuv, correction, self.mode, **kw), True
        return warp_frame(frame.image, correction, self.mode, **kw), False


# policies defined in their own modules register themselves on import
from . import fit_frame as _fit_frame  # noqa: E402,F401  (the ``fit`` policy)
