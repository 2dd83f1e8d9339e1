"""Composing output frames: border policies and the renderer.

A :class:`BorderPolicy` decides how the part of the output that a correction
uncovers is dealt with: filled with a constant (``black``), by replicating or
mirroring the edge (``replicate``, ``reflect``), or hidden by zooming in
(``crop``: one zoom for the whole clip; ``adaptive``: a zoom that follows what
each stretch of the path needs).  Every policy is registered in
:data:`BORDERS` under its name and offers two ways to run:

* :meth:`BorderPolicy.plan` -- per-frame zooms for a whole clip's corrections;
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
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._registry import Registry
from .types import OptionError
from .warp import crop_zooms, required_zoom, warp_frame, warp_i420, zoom_matrix

__all__ = ["BORDERS", "BorderPolicy", "ZoomStream", "Renderer", "make_border"]

BORDERS: Registry = Registry("border policy")


class ZoomStream:
    """Frame-by-frame zoom of a policy: ``step(correction) -> zoom``, in frame order."""

    def step(self, correction: np.ndarray) -> float:
        return 1.0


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

    def plan(self, corrections: np.ndarray) -> np.ndarray:
        """Per-frame zoom (N,) for a whole clip's corrections (N, 3, 3)."""
        return np.ones(len(np.asarray(corrections).reshape(-1, 3, 3)))

    def stream(self) -> ZoomStream:
        """A :class:`ZoomStream` deciding the zoom of each correction as it comes."""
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


class _RisingZoom(ZoomStream):
    """Zoom that rises at once to what a frame needs and relaxes towards 1 slowly.

    The excess over 1 decays by ``exp(-1 / radius)`` per frame, so after a
    shake the zoom eases out over about ``radius`` frames; ``hold`` keeps the
    zoom from ever decreasing (a clip-wide crop seen one frame at a time).
    """

    def __init__(self, policy: BorderPolicy, *, hold: bool):
        self._size = policy.size
        self._max = policy.max_zoom
        self._decay = 1.0 if hold else math.exp(-1.0 / max(1, policy.radius))
        self._zoom = 1.0

    def step(self, correction: np.ndarray) -> float:
        need = float(required_zoom(np.asarray(correction)[None], self._size)[0])
        relaxed = 1.0 + self._decay * (self._zoom - 1.0)
        self._zoom = min(self._max, max(need, relaxed, 1.0))
        return self._zoom


@BORDERS.register("crop")
@dataclass(frozen=True)
class CropBorder(BorderPolicy):
    """One zoom for the whole clip, the least that keeps every border out.

    With a bounded lookahead the zoom is the largest need seen so far: it only
    ever grows, so no border shows after the frame that first needs it.
    """

    name: ClassVar[str] = "crop"
    warp_mode: ClassVar[str] = "replicate"  # a safety net against sub-pixel slivers
    lag: ClassVar[int | None] = None

    def plan(self, corrections: np.ndarray) -> np.ndarray:
        return crop_zooms(corrections, self.size, mode="crop", max_zoom=self.max_zoom)

    def stream(self) -> ZoomStream:
        return _RisingZoom(self, hold=True)


@BORDERS.register("adaptive")
@dataclass(frozen=True)
class AdaptiveBorder(BorderPolicy):
    """A zoom that varies smoothly with what each stretch of the path needs.

    Offline the zoom anticipates each need (a running maximum over
    ``+- radius`` frames, smoothed); with a bounded lookahead it rises at
    once and eases out over about ``radius`` frames.
    """

    name: ClassVar[str] = "adaptive"
    warp_mode: ClassVar[str] = "replicate"
    lag: ClassVar[int | None] = None

    def plan(self, corrections: np.ndarray) -> np.ndarray:
        return crop_zooms(corrections, self.size, mode="adaptive", max_zoom=self.max_zoom,
                          radius=max(1, self.radius))

    def stream(self) -> ZoomStream:
        return _RisingZoom(self, hold=False)


def make_border(name: str, size: tuple[int, int], *, max_zoom: float = 1.5, radius: int = 15) -> BorderPolicy:
    """The border policy registered as ``name`` for ``size`` frames (OptionError if unknown)."""
    return BORDERS.get(name)(size=(int(size[0]), int(size[1])), max_zoom=float(max_zoom), radius=int(radius))


class Renderer:
    """Warps source frames by their corrections under one border policy.

    ``render`` takes a frame object (with ``image`` and optionally ``yuv``
    I420 planes, as :class:`steadyframe.io.Frame`) or a BGR array.
    """

    def __init__(self, policy: BorderPolicy):
        self.policy = policy
        self.mode = policy.warp_mode
        if self.mode not in ("black", "replicate", "reflect"):
            raise OptionError(f"border policy {policy.name!r} has no warp mode {self.mode!r}")

    def render(self, frame, correction: np.ndarray, *, planes: bool = False) -> tuple[np.ndarray, bool]:
        """``(picture, is_planes)``: I420 planes when ``planes`` and the frame has them, else BGR."""
        if isinstance(frame, np.ndarray):
            return warp_frame(frame, correction, self.mode), False
        yuv = getattr(frame, "yuv", None)
        if planes and yuv is not None:
            return warp_i420(yuv, correction, self.mode), True
        return warp_frame(frame.image, correction, self.mode), False
