"""Motion left in a video, measured on its frames: roughness and high-frequency jitter.

:class:`OutputMotion` is fed luma planes one at a time (e.g. from a writer
thread) and registers each frame to the previous one by phase correlation at
low resolution, over the pixels valid in both frames.  The track of the frame
centre is the running sum of those shifts; from it come

* **roughness**: RMS second difference of the centre track, px/frame² -- the
  same definition as the stabilize summary's (shake, not pans: a constant-speed
  pan has zero second difference);
* **high-frequency jitter**: RMS of the centre track minus its Gaussian-smoothed
  version (sigma = ``cutoff_frames / 2``, ends extended point-symmetrically so
  a steady drift at the clip's ends is not counted), px.

Only translation is measured (the frame centre does not move under a rotation
or zoom about it).  Borders -- black fill, or edges replicated by a warp -- are
left out, from an explicit validity mask or, without one, by trimming the runs
of flat pixels that reach each frame edge (:func:`flat_border_mask`); so are
saturated lights and their glow (a lamp moving over a dark scene is not the
scene's motion).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import cv2
import numpy as np
import scipy.fft as sfft
from scipy.ndimage import gaussian_filter1d

from .._lights import FLATTEN_SIGMA, light_mask
from ..types import InputError

__all__ = ["OutputMotion", "roughness_from_frames", "roughness_of_track",
           "hf_jitter_of_track", "flat_border_mask", "MOTION_WIDTH", "JITTER_CUTOFF"]

#: Frames are registered after shrinking by the integer factor that brings their
#: width nearest this (aspect kept): at 320 px the shift of textured footage is
#: found within about 0.05 px RMS of the truth (full-resolution px).
MOTION_WIDTH = 320
#: Cut-off period, frames, separating jitter from intended motion.
JITTER_CUTOFF = 15.0
#: Largest step between neighbouring pixels (0-255 luma, at the registration
#: resolution) still counted as flat when trimming borders without a mask.
FLAT_STEP = 3
#: Longest flat run, as a fraction of the line, still taken for a border: longer
#: runs are flat picture (a white wall), which is kept (it costs the
#: registration nothing, and trimming it could leave nothing to register).
MAX_RUN = 0.3
#: Pixels of the valid region given up next to its edge (registration scale).
ERODE_PX = 3
#: Phase-correlation peaks below this response mean "no reliable match".
MIN_RESPONSE = 0.03
#: Fewest valid pixels, as a fraction of the frame, for a registration.
MIN_VALID = 0.1
#: Sigma (px, registration scale) of the low-pass applied to the cross-power
#: spectrum: the whitened spectrum gives sensor noise at the highest
#: frequencies full weight, which in dark, noisy footage moves the peak.
DENOISE_SIGMA = 1.0


def roughness_of_track(track) -> float:
    """RMS second difference of an (N, 2) centre track, px/frame²; 0 for N < 3."""
    t = np.asarray(track, np.float64).reshape(-1, 2)
    if len(t) < 3:
        return 0.0
    d2 = np.diff(t, n=2, axis=0)
    return float(np.sqrt(np.mean(np.sum(d2 * d2, axis=1))))


def hf_jitter_of_track(track, cutoff_frames: float = JITTER_CUTOFF) -> float:
    """RMS of an (N, 2) track minus its Gaussian-smoothed self, px; 0 for N < 3.

    The smoothing has ``sigma = cutoff_frames / 2``; the track is extended past
    both ends point-symmetrically, so a constant-speed pan scores 0.
    """
    t = np.asarray(track, np.float64).reshape(-1, 2)
    n = len(t)
    if n < 3:
        return 0.0
    sigma = cutoff_frames / 2.0
    pad = int(math.ceil(4 * sigma)) + 1
    ext = np.pad(t, ((pad, pad), (0, 0)), mode="reflect", reflect_type="odd")
    smooth = gaussian_filter1d(ext, sigma=sigma, axis=0, mode="nearest")[pad:pad + n]
    hf = t - smooth
    return float(np.sqrt(np.mean(np.sum(hf * hf, axis=1))))


def flat_border_mask(gray: np.ndarray, step: float = FLAT_STEP) -> np.ndarray:
    """Pixels that are not part of a flat border reaching the frame edge.

    Along each row, the run of pixels from the left edge whose neighbour-to-
    neighbour step is ``<= step`` is border (black fill and horizontally
    replicated edges both qualify); likewise from the right edge, and along
    each column from the top and bottom edges.  A lone edge pixel is not a
    border, nor a run longer than :data:`MAX_RUN` of the line.  Returns an
    (H, W) bool array, True = content.  Flat picture content touching the edge
    (a clear sky) may be trimmed too, which costs a registration nothing: it
    has no texture to register.
    """
    g = np.asarray(gray)
    if g.dtype != np.uint8:
        g = np.clip(g, 0, 255).astype(np.uint8)
    h, w = g.shape
    gt = np.ascontiguousarray(g.T)
    step_x = cv2.absdiff(g[:, 1:], g[:, :-1]) > step     # (h, w-1) True = texture
    step_y = cv2.absdiff(gt[:, 1:], gt[:, :-1]) > step   # (w, h-1), columns as rows

    def runs(edge_steps, length):  # border pixels at the start and at the end of each line
        has = edge_steps.any(axis=1)
        first = np.argmax(edge_steps, axis=1)
        last = length - 2 - np.argmax(np.ascontiguousarray(edge_steps[:, ::-1]), axis=1)
        first[~has] = length - 1
        last[~has] = 0
        cap = MAX_RUN * length
        start = np.where((first > 0) & (first < cap), first + 1, 0).astype(np.int16)
        tail = length - 2 - last
        stop = np.where((tail > 0) & (tail < cap), last + 1, length).astype(np.int16)
        return start, stop

    left, right = runs(step_x, w)
    top, bottom = runs(step_y, h)
    cols = np.arange(w, dtype=np.int16)[None, :]
    rows = np.arange(h, dtype=np.int16)[:, None]
    valid = cols >= left[:, None]
    valid &= cols < right[:, None]
    valid &= rows >= top[None, :]
    valid &= rows < bottom[None, :]
    return valid


def _peak_offset(a: float, b: float, c: float) -> float:
    """Sub-pixel offset of a peak b between neighbours a and c (Gaussian fit)."""
    if a > 0 and c > 0 and b > 0:
        la, lb, lc = math.log(a), math.log(b), math.log(c)
        den = la - 2 * lb + lc
        if den < 0:
            return max(-0.5, min(0.5, 0.5 * (la - lc) / den))
    lo, hi = max(a, 0.0), max(c, 0.0)
    tot = lo + b + hi
    return (hi - lo) / tot if tot > 0 else 0.0


class OutputMotion:
    """Streaming measurer of the motion left in a video (see the module docstring).

    ``push(luma, valid=None)`` registers a frame to the previous one; the
    properties report the measures over everything pushed so far.  It holds
    one low-resolution spectrum and two floats per frame.

    Registration: the plane is shrunk by the integer factor that brings its
    width nearest :data:`MOTION_WIDTH` (area averaging), its local mean
    (:data:`FLATTEN_SIGMA`) is subtracted, it is weighted by a Hann window
    times the valid region (eroded and feathered, so border edges carry no
    structure; saturated lights and their glow are left out of it), and the
    peak of the normalised cross-power spectrum with the previous frame,
    low-passed (:data:`DENOISE_SIGMA`), gives the shift (a Gaussian fit to the
    peak and its neighbours for the sub-pixel part).

    Parameters
    ----------
    width : int
        Target registration width in pixels (default :data:`MOTION_WIDTH`).
    cutoff_frames : float
        Cut-off period of the high-frequency jitter (default 15 frames).
    """

    def __init__(self, width: int = MOTION_WIDTH, cutoff_frames: float = JITTER_CUTOFF):
        if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 16:
            raise InputError(f"width must be an integer >= 16, got {width!r}")
        if not cutoff_frames > 0:
            raise InputError(f"cutoff_frames must be positive, got {cutoff_frames!r}")
        self.width = int(width)
        self.cutoff = float(cutoff_frames)
        self._shape: tuple[int, int] | None = None
        self._small: tuple[int, int] = (0, 0)
        self._factor = 1
        self._hann: np.ndarray | None = None
        self._prev: np.ndarray | None = None
        self._shifts: list[tuple[float, float]] = []
        self._failed = 0
        self._n = 0
        #: Height of the last correlation peak (1 for identical frames; noise
        #: alone gives a few hundredths).
        self.last_response = 0.0

    # ------------------------------------------------------------ input
    def push(self, luma, valid=None) -> tuple[float, float] | None:
        """Add the next frame; return its content shift from the previous frame.

        Parameters
        ----------
        luma : (H, W) uint8 array
            The frame's luma plane (any 2-D numeric array on the 0-255 scale).
        valid : (H, W) bool array, optional
            True where the frame holds picture (e.g. the renderer's coverage).
            Without it, flat border runs reaching the edges are left out
            (:func:`flat_border_mask`).

        Returns
        -------
        (dx, dy) or None
            How far the content moved since the previous frame, full-resolution
            px; None for the first frame.  A pair that cannot be registered
            (too little valid area, no texture) counts as no motion and is
            counted in :attr:`failed`.
        """
        y = np.asarray(luma)
        if y.ndim != 2:
            raise InputError(f"luma must be an (H, W) plane, got shape {y.shape}")
        if self._shape is None:
            self._setup(y.shape)
        elif y.shape != self._shape:
            raise InputError(f"frame {self._n} is {y.shape[1]}x{y.shape[0]}, frame 0 is "
                             f"{self._shape[1]}x{self._shape[0]}")
        if y.dtype != np.uint8:
            y = np.clip(y, 0, 255).astype(np.uint8)
        small = self._shrink(y)
        if valid is None:
            vmask = flat_border_mask(small)
        else:
            v = np.asarray(valid)
            if v.shape != self._shape:
                raise InputError(f"valid mask is {v.shape[1] if v.ndim > 1 else '?'}x"
                                 f"{v.shape[0]}, frame is {self._shape[1]}x{self._shape[0]}")
            vmask = self._shrink(v.astype(np.uint8) * 255) >= 250
        spec = self._spectrum(small, vmask)
        shift = None
        if self._n > 0:
            shift = None if (spec is None or self._prev is None) else self._correlate(self._prev, spec)
            if shift is None:
                self._failed += 1
                shift = (0.0, 0.0)
            self._shifts.append(shift)
        self._prev = spec
        self._n += 1
        return shift

    def _setup(self, shape) -> None:
        h, w = shape
        if h < 16 or w < 16:
            raise InputError(f"frame is {w}x{h}: too small to register (needs 16x16)")
        self._shape = (h, w)
        self._factor = max(1, int(round(w / self.width)))
        sw, sh = w // self._factor, h // self._factor
        if sh < 8:
            self._factor = max(1, h // 8)
            sw, sh = w // self._factor, h // self._factor
        self._small = (sw, sh)
        self._hann = cv2.createHanningWindow((sw, sh), cv2.CV_32F)
        fy = sfft.fftfreq(sh)[:, None]
        fx = sfft.rfftfreq(sw)[None, :]
        f2 = fx * fx + fy * fy
        band = np.exp(-2.0 * math.pi ** 2 * DENOISE_SIGMA ** 2 * f2)
        # scaled so that identical frames still correlate with a peak of 1
        self._band = band / float(sfft.irfft2(band, s=(sh, sw))[0, 0])

    def _shrink(self, plane: np.ndarray) -> np.ndarray:
        f = self._factor
        sw, sh = self._small
        if f == 1:
            return plane[:sh, :sw]
        return cv2.resize(plane[:sh * f, :sw * f], (sw, sh), interpolation=cv2.INTER_AREA)

    def _spectrum(self, small: np.ndarray, vmask: np.ndarray):
        """Phase-only spectrum of the windowed plane, or None (too little valid area)."""
        sh, sw = small.shape
        fs = small.astype(np.float32)
        local = cv2.GaussianBlur(fs, (0, 0), FLATTEN_SIGMA, borderType=cv2.BORDER_REFLECT)
        lights = light_mask(small, local)
        if lights is not None:
            vmask = vmask & ~lights
        fs -= local
        if vmask.all():
            wgt = self._hann
            mean = float(fs.mean())
        else:
            k = 2 * ERODE_PX + 1
            inner = cv2.erode(vmask.astype(np.uint8), np.ones((k, k), np.uint8),
                              borderType=cv2.BORDER_CONSTANT, borderValue=1)
            if cv2.countNonZero(inner) < MIN_VALID * sh * sw:
                return None
            mean = cv2.mean(fs, mask=inner)[0]
            wgt = cv2.blur(inner.astype(np.float32), (k, k))
            wgt *= inner
            wgt *= self._hann
        fs -= mean
        fs *= wgt
        spec = sfft.rfft2(fs)
        mag = np.abs(spec)
        top = float(mag.max())
        if top < 1e-3:
            return None
        mag += 1e-6 * top
        np.reciprocal(mag, out=mag)
        spec *= mag
        return spec

    def _correlate(self, fa: np.ndarray, fb: np.ndarray):
        c = sfft.irfft2(fb * np.conj(fa) * self._band, s=self._small[::-1])
        idx = int(np.argmax(c))
        h, w = c.shape
        py, px = divmod(idx, w)
        self.last_response = float(c[py, px])
        if not c[py, px] >= MIN_RESPONSE:
            return None
        ys = (np.arange(py - 1, py + 2) % h)[:, None]
        xs = (np.arange(px - 1, px + 2) % w)[None, :]
        blk = c[ys, xs]
        dx = px + _peak_offset(blk[1, 0], blk[1, 1], blk[1, 2])
        dy = py + _peak_offset(blk[0, 1], blk[1, 1], blk[2, 1])
        if dx > w / 2:
            dx -= w
        if dy > h / 2:
            dy -= h
        return (dx * self._factor, dy * self._factor)

    # ------------------------------------------------------------ results
    @property
    def frames(self) -> int:
        """Frames pushed."""
        return self._n

    @property
    def failed(self) -> int:
        """Frame pairs that could not be registered (counted as no motion)."""
        return self._failed

    @property
    def shifts(self) -> np.ndarray:
        """(N-1, 2) content shift of each frame from the previous one, px."""
        return np.asarray(self._shifts, np.float64).reshape(-1, 2)

    @property
    def track(self) -> np.ndarray:
        """(N, 2) centre track: frame 0 at (0, 0), then the running sum of the shifts."""
        if self._n == 0:
            return np.zeros((0, 2))
        return np.vstack([np.zeros((1, 2)), np.cumsum(self.shifts, axis=0)])

    @property
    def roughness(self) -> float:
        """RMS second difference of the centre track, px/frame² (0 below 3 frames)."""
        return roughness_of_track(self.track)

    @property
    def hf_jitter(self) -> float:
        """RMS high-frequency part of the centre track, px (0 below 3 frames)."""
        return hf_jitter_of_track(self.track, self.cutoff)

    def summary(self) -> dict:
        """``{"frames", "roughness_px", "hf_jitter_px", "failed_pairs"}`` (JSON-ready)."""
        return {"frames": self._n, "roughness_px": round(self.roughness, 4),
                "hf_jitter_px": round(self.hf_jitter, 4), "failed_pairs": self._failed}


def roughness_from_frames(frames: Iterable, valid_masks: Iterable | None = None, *,
                          width: int = MOTION_WIDTH,
                          cutoff_frames: float = JITTER_CUTOFF) -> dict:
    """Roughness and high-frequency jitter of a video from its frames.

    ``frames`` are luma planes (or BGR frames, reduced to luma); ``valid_masks``
    an optional iterable of (H, W) bool masks in step with them.  Streams: one
    frame is held at a time.  Returns :meth:`OutputMotion.summary`.
    """
    om = OutputMotion(width=width, cutoff_frames=cutoff_frames)
    masks = iter(valid_masks) if valid_masks is not None else None
    for i, f in enumerate(frames):
        arr = np.asarray(f)
        if arr.ndim == 3 and arr.shape[2] == 3:
            arr = cv2.cvtColor(np.ascontiguousarray(arr, dtype=np.uint8), cv2.COLOR_BGR2GRAY)
        elif arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        m = None
        if masks is not None:
            m = next(masks, None)
            if m is None:
                raise InputError(f"valid_masks ended before frame {i}")
        om.push(arr, m)
    if om.frames < 2:
        raise InputError(f"roughness_from_frames: needs at least 2 frames, got {om.frames}")
    return om.summary()
