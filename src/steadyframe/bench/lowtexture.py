"""Low-feature test photographs for ``bench accuracy``: synthetic and cut from clips.

Three synthetic scenes stand for the cases where keypoint channels fail:

* :func:`cloudy_sky`: a smooth vertical gradient, soft large clouds and a
  faint fine grain (about 1.5 grey levels);
* :func:`dark_scene`: a rough surface lit to a mean of about 14 grey levels;
* :func:`plaster_wall`: a light wall with faint stipple, vignetting and a
  hairline crack.

:func:`frames_from_clip` cuts the least textured frames out of a video (the
fewest SIFT keypoints among evenly spaced candidates), and
:func:`write_low_texture_set` writes the scenes as PNG files for
``steadyframe bench accuracy --images DIR``.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..types import InputError, OptionError, OutputError

__all__ = ["cloudy_sky", "dark_scene", "plaster_wall", "SCENES", "frames_from_clip", "write_low_texture_set"]

#: Side of the synthetic scenes (px): large enough for the bench's canvas at
#: 640x480 with 45 degree rotations and 70 px shifts, without upscaling.
SIDE = 1200


def _noise(rng: np.random.Generator, size: int, sigma: float) -> np.ndarray:
    """Zero-mean, unit-std noise blurred by ``sigma`` px."""
    n = rng.standard_normal((size, size)).astype(np.float32)
    if sigma > 0:
        n = cv2.GaussianBlur(n, (0, 0), sigma)
    return n / max(float(n.std()), 1e-6)


def _bgr(gray: np.ndarray, tint=(1.0, 1.0, 1.0)) -> np.ndarray:
    g = np.clip(gray, 0, 255)
    return np.clip(np.dstack([g * tint[0], g * tint[1], g * tint[2]]) + 0.5, 0, 255).astype(np.uint8)


def cloudy_sky(seed: int = 0, size: int = SIDE) -> np.ndarray:
    """A cloudy-sky-like BGR image: gradient, soft clouds, faint grain."""
    rng = np.random.default_rng([seed, 1])
    y = np.linspace(0.0, 1.0, size, dtype=np.float32)[:, None]
    sky = 150.0 + 70.0 * y + np.zeros((1, size), np.float32)
    clouds = 12.0 * _noise(rng, size, 60.0) + 5.0 * _noise(rng, size, 20.0)
    grain = 1.5 * _noise(rng, size, 1.2)
    return _bgr(sky + clouds + grain, (1.08, 1.0, 0.9))


def dark_scene(seed: int = 0, size: int = SIDE) -> np.ndarray:
    """A dark BGR image: a rough surface at a mean of about 14 grey levels."""
    rng = np.random.default_rng([seed, 2])
    rough = 4.0 * _noise(rng, size, 2.0) + 3.0 * _noise(rng, size, 8.0) + 4.0 * _noise(rng, size, 40.0)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    light = 1.0 - 0.5 * ((xx - 0.4) ** 2 + (yy - 0.6) ** 2)
    return _bgr(14.0 * light + rough * light)


def plaster_wall(seed: int = 0, size: int = SIDE) -> np.ndarray:
    """A low-texture BGR wall: light plaster, faint stipple, vignetting, a hairline crack."""
    rng = np.random.default_rng([seed, 3])
    stipple = 2.5 * _noise(rng, size, 1.5) + 2.0 * _noise(rng, size, 6.0)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    wall = 205.0 - 25.0 * ((xx - 0.5) ** 2 + (yy - 0.5) ** 2) * 4
    crack = np.zeros((size, size), np.float32)
    pts = np.cumsum(rng.normal(0, 6, (40, 2)), axis=0) + [size * 0.3, size * 0.2]
    pts[:, 1] = np.linspace(size * 0.15, size * 0.85, len(pts))
    cv2.polylines(crack, [pts.astype(np.int32)], False, 1.0, 1, cv2.LINE_AA)
    crack = cv2.GaussianBlur(crack, (0, 0), 0.8)
    return _bgr(wall + stipple - 14.0 * crack, (0.97, 1.0, 1.02))


#: name -> builder of the synthetic low-feature scenes.
SCENES = {"cloudy_sky": cloudy_sky, "dark_scene": dark_scene, "plaster_wall": plaster_wall}


def frames_from_clip(path: str | os.PathLike, n: int = 2, candidates: int = 8) -> list[np.ndarray]:
    """The ``n`` least textured of ``candidates`` evenly spaced frames of a video (BGR)."""
    cap = cv2.VideoCapture(os.fspath(path))
    if not cap.isOpened():
        raise InputError(f"cannot open video: {path}")
    try:
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or 0
        picks = np.linspace(0.1 * total, 0.9 * total, candidates).astype(int) if total else range(candidates)
        frames = []
        for i in picks:
            cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
            ok, f = cap.read()
            if ok and f is not None:
                frames.append(f)
    finally:
        cap.release()
    if not frames:
        raise InputError(f"no frames could be read from {path}")
    sift = cv2.SIFT_create()
    counts = [len(sift.detect(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), None)) for f in frames]
    order = np.argsort(counts, kind="stable")[:n]
    return [frames[i] for i in sorted(order)]


def write_low_texture_set(folder: str | os.PathLike, clips=(), seed: int = 0, per_clip: int = 2) -> list[str]:
    """Write the synthetic scenes (and ``per_clip`` frames of each video in ``clips``)
    as PNG files into ``folder``; returns their paths."""
    if isinstance(per_clip, bool) or int(per_clip) != per_clip or not 1 <= per_clip <= 100:
        raise OptionError(f"frames per clip must be 1..100, got {per_clip!r}")
    d = Path(folder)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {folder}: {e.strerror or e}") from None
    out = []
    for name, make in SCENES.items():
        p = d / f"{name}.png"
        cv2.imwrite(str(p), make(seed))
        out.append(str(p))
    for clip in clips:
        for k, f in enumerate(frames_from_clip(clip, per_clip)):
            p = d / f"{Path(clip).stem}_{k}.png"
            cv2.imwrite(str(p), f)
            out.append(str(p))
    return out
