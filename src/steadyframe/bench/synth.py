"""Synthetic shaky clips with exact ground truth.

A real photograph (see :mod:`steadyframe.bench.photos`) is resized once into a
*reference* image (the "canvas") large enough that every frame, shaky or
ideal, is cut from inside it; frames are rendered by warping the canvas with
``cv2.warpAffine`` (bilinear), so no border ever shows.

Ground truth, all 3x3 float64 matrices acting on ``[x, y, 1]`` column vectors
(x-y order, pixel centres at integer coordinates, as in :mod:`steadyframe.types`):

* ``ideal_path[i]`` maps reference (canvas) points into ideal frame ``i``: the
  intentional camera motion only (``path``: static / pan / zoom / rotate).
* ``jitter[i]`` maps ideal frame ``i`` points into shaky frame ``i``: the shake
  (translation + a small roll about the frame centre).
* ``shaky_path[i] = jitter[i] @ ideal_path[i]`` maps reference points into
  shaky frame ``i``.
* ``motions()[i] = shaky_path[i+1] @ inv(shaky_path[i])`` maps shaky frame
  ``i`` to shaky frame ``i + 1`` (the exact inter-frame motion a motion
  estimator should find).

Intensity classes are defined by the mean inter-frame displacement of the frame
centre caused by the shake (``jitter[i+1] @ inv(jitter[i])`` applied to the
centre; for ``path="static"`` this is exactly the shaky clip's own motion):
``low`` < 1 px, ``medium`` 1-3 px, ``high`` >= 3 px.  Each clip is normalised to
hit :data:`INTENSITY_TARGETS` exactly, whatever the seed.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ..types import OptionError, OutputError
from .photos import load_photo

__all__ = [
    "PATHS",
    "JITTERS",
    "INTENSITIES",
    "INTENSITY_TARGETS",
    "INTENSITY_MAX_ROLL_DEG",
    "SynthSpec",
    "SynthClip",
    "synthesize",
    "write_clip",
    "centre_displacement",
]

PATHS = ("static", "pan", "zoom", "rotate")
JITTERS = ("vibration", "impacts", "handheld")
INTENSITIES = ("low", "medium", "high")

#: Mean inter-frame displacement of the frame centre (px) each class is scaled to.
INTENSITY_TARGETS = {"low": 0.5, "medium": 1.75, "high": 5.0}
#: Largest roll (degrees) of the shake in each class.
INTENSITY_MAX_ROLL_DEG = {"low": 0.15, "medium": 0.4, "high": 0.8}
#: Class boundaries on the mean centre displacement (px): [lo, hi).
INTENSITY_CLASSES = {"low": (0.0, 1.0), "medium": (1.0, 3.0), "high": (3.0, math.inf)}

# Roll is scaled so that its mean inter-frame motion at half the frame height
# is this fraction of the translational target (then capped by the max roll).
_ROLL_SHARE = 0.35


# --------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class SynthSpec:
    """What to synthesise.  Frozen; validated on construction (OptionError).

    Attributes
    ----------
    photo : str
        A name from :data:`~steadyframe.bench.photos.PHOTOS` or an image path.
    size : (w, h)
        Frame size in pixels.
    n_frames, fps
        Length and rate of the clip.
    path : {"static", "pan", "zoom", "rotate"}
        Intentional camera motion (kept by a good stabiliser).
    jitter : {"vibration", "impacts", "handheld"}
        Kind of shake: sinusoids at 6-15 Hz (tracks, motors); sparse decaying
        jolts (falling rock, bumps); band-limited 0.5-4 Hz drift + tremor.
    intensity : {"low", "medium", "high"}
        Shake strength, see :data:`INTENSITY_TARGETS`.
    low_light : bool
        Gamma darkening and reduced contrast of the scene.
    noise : float
        Sensor noise sigma in grey levels (shaky frames only).
    blur : float
        Motion blur of shaky frames along the shake velocity; kernel length is
        ``blur * |velocity|`` px (velocity in px/frame; 0.5 ~ a half-frame exposure).
    moving_object : bool
        Add an independently moving textured patch (a distractor that does not
        follow the camera).
    object_size : float
        Side of that patch as a fraction of the frame's shorter side.
    seed : int
        Seeds every random choice; same spec -> identical clip.
    """

    photo: str = "astronaut"
    size: tuple[int, int] = (640, 360)
    n_frames: int = 150
    fps: float = 30.0
    path: str = "static"
    jitter: str = "handheld"
    intensity: str = "medium"
    low_light: bool = False
    noise: float = 0.0
    blur: float = 0.0
    moving_object: bool = False
    object_size: float = 0.28
    seed: int = 0

    def __post_init__(self):
        def bad(msg):
            raise OptionError(msg)

        if not isinstance(self.photo, (str, os.PathLike)) or not os.fspath(self.photo):
            bad(f"photo must be a photo name or an image path, got {self.photo!r}")
        object.__setattr__(self, "photo", os.fspath(self.photo))
        try:
            w, h = self.size
            if int(w) != w or int(h) != h:
                raise TypeError
            w, h = int(w), int(h)
        except (TypeError, ValueError):
            bad(f"size must be (width, height) integers, got {self.size!r}")
        if not (16 <= w <= 8192 and 16 <= h <= 8192):
            bad(f"size must be between 16 and 8192 px per side, got {w}x{h}")
        object.__setattr__(self, "size", (w, h))
        if isinstance(self.n_frames, bool) or int(self.n_frames) != self.n_frames:
            bad(f"n_frames must be an integer, got {self.n_frames!r}")
        object.__setattr__(self, "n_frames", int(self.n_frames))
        if not 2 <= self.n_frames <= 10_000_000:
            bad(f"n_frames must be between 2 and 10000000, got {self.n_frames}")
        fps = float(self.fps)
        if not (math.isfinite(fps) and 1.0 <= fps <= 1000.0):
            bad(f"fps must be between 1 and 1000, got {self.fps!r}")
        object.__setattr__(self, "fps", fps)
        if self.path not in PATHS:
            bad(f"unknown path {self.path!r}; choose one of {', '.join(PATHS)}")
        if self.jitter not in JITTERS:
            bad(f"unknown jitter {self.jitter!r}; choose one of {', '.join(JITTERS)}")
        if self.intensity not in INTENSITIES:
            bad(f"unknown intensity {self.intensity!r}; choose one of {', '.join(INTENSITIES)}")
        noise = float(self.noise)
        if not (math.isfinite(noise) and 0.0 <= noise <= 100.0):
            bad(f"noise must be a sigma between 0 and 100 grey levels, got {self.noise!r}")
        object.__setattr__(self, "noise", noise)
        blur = float(self.blur)
        if not (math.isfinite(blur) and 0.0 <= blur <= 10.0):
            bad(f"blur must be between 0 and 10, got {self.blur!r}")
        object.__setattr__(self, "blur", blur)
        object.__setattr__(self, "low_light", bool(self.low_light))
        object.__setattr__(self, "moving_object", bool(self.moving_object))
        size = float(self.object_size)
        if not (math.isfinite(size) and 0.05 <= size <= 0.9):
            bad(f"object size must be 0.05..0.9 of the frame's shorter side, got {self.object_size!r}")
        object.__setattr__(self, "object_size", size)
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            bad(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["size"] = list(self.size)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SynthSpec":
        d = dict(d)
        if "size" in d:
            d["size"] = tuple(d["size"])
        return cls(**d)


# --------------------------------------------------------------------------- helpers


def _T(tx, ty) -> np.ndarray:
    return np.array([[1.0, 0.0, tx], [0.0, 1.0, ty], [0.0, 0.0, 1.0]])


def _apply(M: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply (..., 3, 3) matrices to (K, 2) points -> (..., K, 2)."""
    p = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)  # K,3
    q = np.einsum("...ij,kj->...ki", M, p)
    return q[..., :2] / q[..., 2:3]


def centre_displacement(matrices: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Per-step displacement (px) of the frame centre under consecutive matrices.

    ``matrices`` is ``(N, 3, 3)`` with each matrix mapping a common frame into
    frame ``i`` (e.g. ``jitter`` or ``shaky_path``); returns ``(N-1,)``
    magnitudes of ``M[i+1] @ inv(M[i])`` applied to the centre, minus the centre.
    """
    M = np.asarray(matrices, np.float64)
    w, h = size
    c = np.array([[(w - 1) / 2.0, (h - 1) / 2.0]])
    steps = M[1:] @ np.linalg.inv(M[:-1])
    d = _apply(steps, c)[:, 0, :] - c[0]
    return np.hypot(d[:, 0], d[:, 1])


def _mean_step(sig: np.ndarray) -> float:
    """Mean magnitude of sample-to-sample change of an (N,) or (N, k) signal."""
    d = np.diff(sig, axis=0)
    if d.ndim == 1:
        return float(np.mean(np.abs(d)))
    return float(np.mean(np.sqrt(np.sum(d * d, axis=1))))


def _unit(sig: np.ndarray) -> np.ndarray:
    s = _mean_step(sig)
    return sig / s if s > 0 else sig


def _sines(t, rng, n, f_lo, f_hi, *, amp_pow=0.0, log=False):
    """Sum of ``n`` sinusoids, frequencies in [f_lo, f_hi], random phases."""
    if log:
        f = np.exp(rng.uniform(np.log(f_lo), np.log(f_hi), n))
    else:
        f = rng.uniform(f_lo, f_hi, n)
    a = rng.uniform(0.5, 1.0, n) * f ** (-amp_pow)
    ph = rng.uniform(0.0, 2 * np.pi, n)
    out = np.zeros_like(t)
    for fk, ak, pk in zip(f, a, ph):
        out += ak * np.sin(2 * np.pi * fk * t + pk)
    return out


def _shake_signals(spec: SynthSpec, rng: np.random.Generator) -> np.ndarray:
    """Unit-shape shake signals (N, 3): columns x, y (px-like), roll (rad-like)."""
    n, fps = spec.n_frames, spec.fps
    t = np.arange(n) / fps
    nyq = 0.48 * fps
    out = np.zeros((n, 3))
    if spec.jitter == "vibration":
        hi = min(15.0, nyq)
        lo = min(6.0, 0.5 * hi)
        for k in range(3):
            s = _sines(t, rng, 4, lo, hi)
            fm, pm = rng.uniform(0.1, 0.4), rng.uniform(0, 2 * np.pi)
            out[:, k] = s * (1.0 + 0.25 * np.sin(2 * np.pi * fm * t + pm))
    elif spec.jitter == "handheld":
        t_hi = min(12.0, nyq)
        t_lo = min(8.0, 0.6 * t_hi)
        for k in range(3):
            drift = _unit(_sines(t, rng, 8, 0.5, min(4.0, nyq), amp_pow=1.0, log=True))
            tremor = _unit(_sines(t, rng, 4, t_lo, t_hi))
            out[:, k] = 0.8 * drift + 0.2 * tremor
    else:  # impacts: sparse jolts, exponentially decaying ringing, over a faint hum
        dur = n / fps
        rate = 2.0  # impacts per second
        n_imp = max(1, int(rng.poisson(rate * dur)))
        t0s = rng.uniform(0.0, dur, n_imp)
        if n_imp == 1:
            t0s[0] = rng.uniform(0.0, 0.5 * dur)
        hi = min(15.0, nyq)
        lo = min(6.0, 0.5 * hi)
        for k in range(3):
            out[:, k] = _sines(t, rng, 3, lo, hi)
        spikes = np.zeros((n, 3))
        for t0 in t0s:
            tau = rng.uniform(0.15, 0.4)
            f = rng.uniform(4.0, min(10.0, nyq))
            amp = rng.uniform(0.4, 1.0)
            direc = rng.normal(size=3)
            direc /= np.linalg.norm(direc) + 1e-12
            i0 = int(math.ceil(t0 * fps - 1e-9))
            i1 = min(n, i0 + int(math.ceil(8 * tau * fps)) + 1)
            if i0 >= n:
                continue
            dt = t[i0:i1] - t0
            r = np.exp(-dt / tau) * np.cos(2 * np.pi * f * dt)
            spikes[i0:i1] += amp * r[:, None] * direc[None, :]
        # the hum carries ~10% of the inter-frame motion, the jolts the rest
        for k in range(3):
            hum = out[:, k]
            out[:, k] = 0.9 * _unit(spikes[:, k]) + 0.1 * _unit(hum)
    return out


def _path_params(spec: SynthSpec):
    """Intentional motion: camera position (N,2) px, zoom (N,), roll (N,) rad."""
    n, fps = spec.n_frames, spec.fps
    w, h = spec.size
    t = np.arange(n) / fps
    pos = np.zeros((n, 2))
    zoom = np.ones(n)
    roll = np.zeros(n)
    if spec.path == "pan":
        pos[:, 0] = 0.25 * w * np.sin(2 * np.pi * t / 10.0)
        pos[:, 1] = 0.06 * h * np.sin(2 * np.pi * t / 17.0)
    elif spec.path == "zoom":
        zoom = np.exp(0.18 * np.sin(2 * np.pi * t / 12.0))
    elif spec.path == "rotate":
        roll = np.deg2rad(6.0) * np.sin(2 * np.pi * t / 10.0)
    return pos, zoom, roll


def _similarity(scale, angle, tx, ty) -> np.ndarray:
    """(N,3,3) matrices x -> s R(angle) x + t."""
    n = len(angle)
    c, s = np.cos(angle) * scale, np.sin(angle) * scale
    M = np.zeros((n, 3, 3))
    M[:, 0, 0], M[:, 0, 1], M[:, 0, 2] = c, -s, tx
    M[:, 1, 0], M[:, 1, 1], M[:, 1, 2] = s, c, ty
    M[:, 2, 2] = 1.0
    return M


def _jitter_matrices(spec: SynthSpec, shape: np.ndarray) -> np.ndarray:
    """Scale unit shake signals to the intensity class; (N,3,3) about frame centre."""
    w, h = spec.size
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    target = INTENSITY_TARGETS[spec.intensity]
    max_roll = np.deg2rad(INTENSITY_MAX_ROLL_DEG[spec.intensity])
    txy = _unit(shape[:, :2]) * target
    th = _unit(shape[:, 2])
    k = _ROLL_SHARE * target / (h / 2.0)
    peak = float(np.max(np.abs(th))) if len(th) else 0.0
    if peak > 0:
        k = min(k, max_roll / peak)
    th = th * k

    def build(txy):
        # rotation about the frame centre, then translation
        c, s = np.cos(th), np.sin(th)
        tx = cx - c * cx + s * cy + txy[:, 0]
        ty = cy - s * cx - c * cy + txy[:, 1]
        return _similarity(1.0, th, tx, ty)

    J = build(txy)
    for _ in range(3):  # rescale so the exact centre metric hits the target
        m = float(np.mean(centre_displacement(J, spec.size)))
        if m <= 0:
            break
        txy = txy * (target / m)
        J = build(txy)
    return J


# --------------------------------------------------------------------------- clip


@dataclass(eq=False)
class SynthClip:
    """A synthesised clip: ground truth matrices plus lazy frame rendering.

    Frames are rendered on demand (``shaky_frames()``, ``ideal_frames()``,
    ``render_shaky(i)``, ``render_ideal(i)``); only the reference image and the
    per-frame matrices are held in memory.
    """

    spec: SynthSpec
    ideal_path: np.ndarray  # (N,3,3) reference -> ideal frame i
    jitter: np.ndarray  # (N,3,3) ideal frame i -> shaky frame i
    shaky_path: np.ndarray  # (N,3,3) reference -> shaky frame i
    reference: np.ndarray = field(repr=False)  # (Hc, Wc, 3) uint8 BGR canvas
    object_path: np.ndarray | None = field(default=None, repr=False)  # (N,3,3) patch -> reference
    object_patch: np.ndarray | None = field(default=None, repr=False)

    # ---------------------------------------------------------------- truth
    @property
    def n_frames(self) -> int:
        return int(self.ideal_path.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        return self.spec.size

    def __len__(self) -> int:
        return self.n_frames

    def motions(self) -> np.ndarray:
        """(N-1,3,3): ``motions[i]`` maps shaky frame i to shaky frame i+1."""
        P = self.shaky_path
        return P[1:] @ np.linalg.inv(P[:-1])

    def ideal_motions(self) -> np.ndarray:
        """(N-1,3,3): inter-frame motions of the ideal clip."""
        P = self.ideal_path
        return P[1:] @ np.linalg.inv(P[:-1])

    def trajectory(self) -> np.ndarray:
        """(N,3,3): ``C[i]`` maps shaky frame 0 to shaky frame i (``C[0] = I``)."""
        return self.shaky_path @ np.linalg.inv(self.shaky_path[0])

    def stats(self) -> dict:
        """Shake amplitudes: centre displacement, translation and roll extents."""
        w, h = self.size
        cd = centre_displacement(self.jitter, self.size)
        c = np.array([[(w - 1) / 2.0, (h - 1) / 2.0]])
        off = _apply(self.jitter, c)[:, 0, :] - c[0]
        off = off - off.mean(axis=0)
        roll = np.degrees(np.arctan2(self.jitter[:, 1, 0], self.jitter[:, 0, 0]))
        corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
        corner_steps = _apply(self.jitter[1:] @ np.linalg.inv(self.jitter[:-1]), corners) - corners
        return {
            "mean_centre_step_px": float(cd.mean()),
            "max_centre_step_px": float(cd.max()),
            "mean_corner_step_px": float(np.mean(np.hypot(corner_steps[..., 0], corner_steps[..., 1]))),
            "rms_offset_px": float(np.sqrt(np.mean(np.sum(off * off, axis=1)))),
            "max_offset_px": float(np.max(np.hypot(off[:, 0], off[:, 1]))),
            "max_roll_deg": float(np.max(np.abs(roll))),
            "rms_roll_deg": float(np.sqrt(np.mean(roll**2))),
        }

    def truth_dict(self) -> dict:
        """JSON-serialisable ground truth (spec, conventions, per-frame matrices)."""
        rh, rw = self.reference.shape[:2]

        def lst(a):
            return np.round(np.asarray(a, np.float64), 12).tolist()

        d = {
            "format": "steadyframe-synth-truth",
            "version": 1,
            "spec": self.spec.to_dict(),
            "size": list(self.size),
            "fps": self.spec.fps,
            "n_frames": self.n_frames,
            "reference_size": [int(rw), int(rh)],
            "conventions": (
                "3x3 matrices act on [x, y, 1] column vectors, pixel centres at integer "
                "coordinates; ideal_path[i]: reference -> ideal frame i; jitter[i]: ideal "
                "frame i -> shaky frame i; shaky_path[i] = jitter[i] @ ideal_path[i]; "
                "motions[i]: shaky frame i -> shaky frame i+1"
            ),
            "stats": self.stats(),
            "ideal_path": lst(self.ideal_path),
            "jitter": lst(self.jitter),
            "shaky_path": lst(self.shaky_path),
            "motions": lst(self.motions()),
        }
        if self.object_path is not None:
            d["object_path"] = lst(self.object_path)
        return d

    # ---------------------------------------------------------------- rendering
    def _warp(self, image: np.ndarray, M: np.ndarray, border_value=0) -> np.ndarray:
        w, h = self.size
        return cv2.warpAffine(image, np.ascontiguousarray(M[:2]), (w, h), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=border_value)

    def _composite_object(self, frame: np.ndarray, to_frame: np.ndarray, i: int) -> None:
        if self.object_path is None:
            return
        w, h = self.size
        patch = self.object_patch
        ph, pw = patch.shape[:2]
        F = to_frame @ self.object_path[i]
        corners = np.array([[-1, -1], [pw, -1], [pw, ph], [-1, ph]], float)
        q = _apply(F, corners)
        x0, y0 = max(0, int(np.floor(q[:, 0].min()))), max(0, int(np.floor(q[:, 1].min())))
        x1, y1 = min(w, int(np.ceil(q[:, 0].max())) + 1), min(h, int(np.ceil(q[:, 1].max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        G = _T(-x0, -y0) @ F
        size = (x1 - x0, y1 - y0)
        warped = cv2.warpAffine(patch, G[:2], size, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        alpha = cv2.warpAffine(np.ones((ph, pw), np.float32), G[:2], size, flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)[..., None]
        roi = frame[y0:y1, x0:x1].astype(np.float32)
        roi += alpha * (warped.astype(np.float32) - roi)
        frame[y0:y1, x0:x1] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)

    def _velocity(self, i: int) -> np.ndarray:
        """Shake velocity of the frame centre at frame i, px/frame (central difference)."""
        w, h = self.size
        c = np.array([[(w - 1) / 2.0, (h - 1) / 2.0]])
        a, b = max(0, i - 1), min(self.n_frames - 1, i + 1)
        if b == a:
            return np.zeros(2)
        p = _apply(self.jitter[[a, b]], c)[:, 0, :]
        return (p[1] - p[0]) / (b - a)

    def _blur(self, frame: np.ndarray, i: int) -> np.ndarray:
        v = self._velocity(i)
        length = self.spec.blur * float(np.hypot(v[0], v[1]))
        if length < 0.5:
            return frame
        k = _line_kernel(v / np.hypot(v[0], v[1]), length)
        return cv2.filter2D(frame, -1, k, borderType=cv2.BORDER_REPLICATE)

    def render_ideal(self, i: int) -> np.ndarray:
        """Ideal frame i: (h, w, 3) uint8 BGR (no shake, no noise, no blur)."""
        frame = self._warp(self.reference, self.ideal_path[i])
        self._composite_object(frame, self.ideal_path[i], i)
        return frame

    def render_shaky(self, i: int) -> np.ndarray:
        """Shaky frame i: (h, w, 3) uint8 BGR, with blur and noise if asked."""
        frame = self._warp(self.reference, self.shaky_path[i])
        self._composite_object(frame, self.shaky_path[i], i)
        if self.spec.blur > 0:
            frame = self._blur(frame, i)
        if self.spec.noise > 0:
            # cv2's RNG is ~3x faster than numpy's; seeded per frame -> deterministic
            ss = np.random.SeedSequence([self.spec.seed, i, 0x5EED])
            cv2.setRNGSeed(int(ss.generate_state(1)[0] & 0x7FFFFFFF))
            noise = np.empty(frame.shape, np.int16)
            sd = float(self.spec.noise)
            cv2.randn(noise, (0.0,) * frame.shape[2], (sd,) * frame.shape[2])
            frame = cv2.add(frame, noise, dtype=cv2.CV_8U)
        return frame

    def shaky_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield shaky frames ``start .. stop-1`` one at a time."""
        stop = self.n_frames if stop is None else min(stop, self.n_frames)
        for i in range(start, stop):
            yield self.render_shaky(i)

    def ideal_frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """Yield ideal frames ``start .. stop-1`` one at a time."""
        stop = self.n_frames if stop is None else min(stop, self.n_frames)
        for i in range(start, stop):
            yield self.render_ideal(i)


def _line_kernel(direction: np.ndarray, length: float) -> np.ndarray:
    """Normalised anti-aliased line kernel of ``length`` px along ``direction``."""
    r = int(math.ceil(length / 2.0)) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float64)
    n = max(2, int(math.ceil(length * 8)))
    s = np.linspace(-length / 2.0, length / 2.0, n)
    xs, ys = r + s * direction[0], r + s * direction[1]
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                        (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(k, (y0 + dy, x0 + dx), wgt)
    return (k / k.sum()).astype(np.float32)


def _low_light(img: np.ndarray) -> np.ndarray:
    x = np.arange(256) / 255.0
    lut = 255.0 * (0.02 + 0.42 * x**2.2)  # gamma darkening + reduced contrast
    return cv2.LUT(img, np.clip(lut + 0.5, 0, 255).astype(np.uint8))


def synthesize(spec: SynthSpec) -> SynthClip:
    """Build the ground truth of ``spec`` and a clip that renders its frames lazily."""
    if not isinstance(spec, SynthSpec):
        raise OptionError(f"synthesize() takes a SynthSpec, got {type(spec).__name__}")
    photo = load_photo(spec.photo)
    rng = np.random.default_rng([spec.seed, 0x57AB])
    w, h = spec.size
    n = spec.n_frames
    fc = np.array([(w - 1) / 2.0, (h - 1) / 2.0])

    # intentional motion in "world" coordinates (origin = reference centre)
    pos, zoom, roll = _path_params(spec)
    # world -> ideal frame: x_f = fc + z R(-roll) (x - pos)
    c, s = np.cos(-roll) * zoom, np.sin(-roll) * zoom
    V = _similarity(1.0, np.zeros(n), 0, 0)
    V[:, 0, 0], V[:, 0, 1], V[:, 1, 0], V[:, 1, 1] = c, -s, s, c
    V[:, 0, 2] = fc[0] - (c * pos[:, 0] - s * pos[:, 1])
    V[:, 1, 2] = fc[1] - (s * pos[:, 0] + c * pos[:, 1])

    J = _jitter_matrices(spec, _shake_signals(spec, rng))
    S = J @ V  # world -> shaky frame

    # world extent that all frames (shaky and ideal) see
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    ext = np.zeros(2)
    for M in (V, S):
        for a in range(0, n, 4096):  # chunks keep temporaries small on long clips
            q = _apply(np.linalg.inv(M[a:a + 4096]), corners)
            ext = np.maximum(ext, np.abs(q).reshape(-1, 2).max(axis=0))
    ph, pw = photo.shape[:2]
    need_w, need_h = 2 * ext[0] + 6, 2 * ext[1] + 6  # +>=2 px each side for bilinear
    scale = max(need_w / pw, need_h / ph)
    rw, rh = int(math.ceil(pw * scale)), int(math.ceil(ph * scale))
    if rw * rh > 120_000_000:
        raise OptionError(f"the shake and path need a {rw}x{rh} reference image; too large")
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
    reference = cv2.resize(photo, (rw, rh), interpolation=interp)
    if spec.low_light:
        reference = _low_light(reference)
    rc = np.array([(rw - 1) / 2.0, (rh - 1) / 2.0])
    W2R = _T(*rc)  # world -> reference
    R2W = _T(*(-rc))
    ideal_path = V @ R2W
    shaky_path = J @ ideal_path

    object_path = patch = None
    if spec.moving_object:
        orng = np.random.default_rng([spec.seed, 0x0B1E])
        other = "chelsea" if spec.photo != "chelsea" else "coffee"
        src = load_photo(other)
        side = max(8, int(round(spec.object_size * min(w, h))))
        sh, sw = src.shape[:2]
        m = min(sh, sw)
        crop = src[(sh - m) // 2:(sh - m) // 2 + m, (sw - m) // 2:(sw - m) // 2 + m]
        patch = cv2.resize(crop, (side, side), interpolation=cv2.INTER_AREA)
        if spec.low_light:
            patch = _low_light(patch)
        t = np.arange(n) / spec.fps
        p1, p2, p3 = orng.uniform(0, 2 * np.pi, 3)
        qx = 0.3 * w * np.sin(2 * np.pi * t / 7.3 + p1)
        qy = 0.25 * h * np.sin(2 * np.pi * t / 5.1 + p2)
        ang = np.deg2rad(20.0) * np.sin(2 * np.pi * t / 6.0 + p3)
        pc = (side - 1) / 2.0
        O = _similarity(1.0, ang, qx, qy) @ _T(-pc, -pc)  # patch -> world
        object_path = W2R @ O

    return SynthClip(spec=spec, ideal_path=ideal_path, jitter=J, shaky_path=shaky_path,
                     reference=reference, object_path=object_path, object_patch=patch)


# --------------------------------------------------------------------------- writing


def _encode(frames, path: Path, size, fps: float, codec: str) -> None:
    import av

    w, h = size
    rate = Fraction(fps).limit_denominator(1001)
    with av.open(str(path), mode="w") as container:
        if codec == "h264":
            stream = container.add_stream("libx264", rate=rate)
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": "18", "preset": "medium"}
        else:
            stream = container.add_stream("ffv1", rate=rate)
            stream.pix_fmt = "bgr0"
        stream.width, stream.height = w, h
        stream.codec_context.time_base = 1 / rate
        for i, img in enumerate(frames):
            vf = av.VideoFrame.from_ndarray(img, format="bgr24")
            vf.pts = i
            vf.time_base = 1 / rate
            for pkt in stream.encode(vf):
                container.mux(pkt)
        for pkt in stream.encode():
            container.mux(pkt)


def write_clip(clip: SynthClip, folder: str | os.PathLike, *, codec: str = "h264") -> dict:
    """Write ``shaky.mp4`` (h264) or ``shaky.mkv`` (ffv1), ``ideal.mkv`` (ffv1
    lossless) and ``truth.json`` into ``folder``; return their paths by key
    ``"shaky"``, ``"ideal"``, ``"truth"``.
    """
    if codec not in ("h264", "ffv1"):
        raise OptionError(f"unknown codec {codec!r}; choose h264 or ffv1")
    w, h = clip.size
    if codec == "h264" and (w % 2 or h % 2):
        raise OptionError(f"h264 needs an even frame size, got {w}x{h}")
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {folder}: {e.strerror or e}") from None
    paths = {
        "shaky": folder / ("shaky.mp4" if codec == "h264" else "shaky.mkv"),
        "ideal": folder / "ideal.mkv",
        "truth": folder / "truth.json",
    }
    fps = clip.spec.fps
    try:
        _encode(clip.shaky_frames(), paths["shaky"], clip.size, fps, codec)
        _encode(clip.ideal_frames(), paths["ideal"], clip.size, fps, "ffv1")
        with open(paths["truth"], "w") as f:
            json.dump(clip.truth_dict(), f)
    except OSError as e:
        raise OutputError(f"cannot write into {folder}: {e.strerror or e}") from None
    return paths
