"""``steadyframe bench lowlight``: high-frequency jitter removed in low light with a moving lamp.

The synthetic clip (:func:`lamp_clip`) is a synthetic shaky clip of a dark,
noisy, textured scene (the suite's low-light darkening, sensor noise) over
which a lamp moves on its own path: a saturated disc with glare that also
lights a pool of the scene around it, so both the lamp and the light it casts
move independently of the camera.

Two measures of high-frequency jitter (the part of the motion above a
15-frame cut-off period), input against output:

* **exact** (synthetic clips only): from the ground truth, the misalignment of
  the input (the clip's shake) and of the output (the stabilizer's correction
  applied to that shake), :func:`~steadyframe.bench.jitter.path_jitter`;
* **measured** (any video): the no-reference measure of
  :class:`~steadyframe.metrics.OutputMotion` (phase correlation of consecutive
  frames, borders left out) on the input and on the output video.

:func:`run_lowlight` stabilizes with the default settings and returns both
with the share of jitter removed; :func:`format_lowlight` prints the table.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from ..types import InputError, OptionError
from .jitter import _read_video, path_jitter
from .synth import SynthClip, SynthSpec, _encode, synthesize

__all__ = ["lamp_clip", "lamp_frames", "hf_jitter_of_video", "run_lowlight", "format_lowlight"]


def lamp_clip(size=(480, 272), n_frames: int = 120, seed: int = 0, *, photo: str = "brick",
              jitter: str = "vibration", intensity: str = "high") -> SynthClip:
    """The ground truth and scene of a low-light shaky clip; :func:`lamp_frames` renders it
    darkened further (:data:`DARKEN`), with the lamp and sensor noise."""
    return synthesize(SynthSpec(photo=photo, size=tuple(size), n_frames=n_frames, path="pan", jitter=jitter,
                                intensity=intensity, low_light=True, noise=0.0, seed=seed))


#: Where the lamp is: ``moving`` on its own path over the picture (a lamp carried
#: by someone else), ``fixed`` in the frame (the robot's own headlamp: its pool of
#: light stays put while the scene shakes under it).
LAMPS = ("moving", "fixed")


def _lamp_centre(i: int, size, fps: float, lamp: str = "moving") -> tuple[float, float]:
    w, h = size
    if lamp == "fixed":
        return (0.5 * w, 0.55 * h)
    t = i / fps
    return (w * (0.5 + 0.32 * math.sin(2 * math.pi * t / 3.7)),
            h * (0.45 + 0.25 * math.sin(2 * math.pi * t / 2.9 + 1.0)))


#: Scene gain on top of the suite's low-light curve (mean luma about 12).
DARKEN = 0.2
#: Sensor noise sigma of the lamp clip, grey levels.
NOISE = 8.0


def lamp_frames(clip: SynthClip, noise: float = NOISE, lamp: str = "moving"):
    """Yield the clip's shaky frames, darkened, with the lamp (:data:`LAMPS`) drawn in and
    sensor noise of sigma ``noise`` grey levels added (BGR uint8, deterministic per clip seed)."""
    if lamp not in LAMPS:
        raise OptionError(f"unknown lamp {lamp!r}; choose one of {', '.join(LAMPS)}")
    w, h = clip.size
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = 0.045 * h
    sd = float(noise)
    rng = np.random.default_rng([clip.spec.seed, 0x1A4B])
    for i, frame in enumerate(clip.shaky_frames()):
        cx, cy = _lamp_centre(i, clip.size, clip.spec.fps, lamp)
        d2 = (xx - cx) ** 2 + (yy - cy) ** 2
        pool = 1.0 + 2.0 * np.exp(-d2 / (2 * (5 * r) ** 2))      # the light it casts
        glare = 255.0 * np.exp(-d2 / (2 * (1.6 * r) ** 2))
        f = DARKEN * frame.astype(np.float32) * pool[..., None] + glare[..., None]
        f[d2 <= r * r] = 255.0
        if sd > 0:
            f += rng.normal(0.0, sd, f.shape).astype(np.float32)
        yield np.clip(f + 0.5, 0, 255).astype(np.uint8)


def hf_jitter_of_video(path: str | os.PathLike, max_frames: int | None = None) -> dict:
    """No-reference high-frequency jitter (px) and roughness of a video (``OutputMotion``)."""
    from ..metrics import OutputMotion

    om = OutputMotion()
    for k, f in enumerate(_read_video(os.fspath(path))):
        if max_frames is not None and k >= max_frames:
            break
        om.push(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    return om.summary()


def _trimmed(src: Path, folder: Path, max_frames: int) -> tuple[Path, int, tuple[int, int], float]:
    import av

    try:
        with av.open(os.fspath(src)) as c:
            st = c.streams.video[0]
            fps = float(st.average_rate or 30)
    except (av.error.FFmpegError, IndexError, FileNotFoundError):
        raise InputError(f"cannot read video {src}") from None
    frames = []
    for k, f in enumerate(_read_video(os.fspath(src))):
        if k >= max_frames:
            break
        frames.append(f)
    if len(frames) < 3:
        raise InputError(f"{src}: fewer than 3 frames")
    h, w = frames[0].shape[:2]
    out = folder / "input.mkv"
    _encode(frames, out, (w, h), fps, "ffv1")
    return out, len(frames), (w, h), fps


def run_lowlight(video: str | os.PathLike | None = None, *, max_frames: int = 240, size=(480, 272),
                 n_frames: int = 120, seed: int = 0, jitter: str = "vibration", lamp: str = "moving",
                 preset: str = "default", **options) -> dict:
    """Stabilize the synthetic lamp clip (shake ``jitter``: vibration, impacts or handheld;
    ``lamp`` one of :data:`LAMPS`) or ``video`` (its first ``max_frames`` frames) with
    ``preset`` and ``options``; return the input and output jitter and the share removed."""
    from ..api import stabilize

    if not 3 <= int(max_frames) <= 100_000:
        raise OptionError(f"frames must be 3..100000, got {max_frames}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="steadyframe-lowlight-") as tmp:
        tmp = Path(tmp)
        clip = None
        if video is None:
            clip = lamp_clip(size, n_frames, seed, jitter=jitter)
            src = tmp / "input.mkv"
            _encode(lamp_frames(clip, lamp=lamp), src, clip.size, clip.spec.fps, "ffv1")
            where = "" if lamp == "moving" else f", lamp {lamp}"
            name, frames = f"synthetic lamp {clip.size[0]}x{clip.size[1]} {jitter}{where}", clip.n_frames
        else:
            if not Path(video).is_file():
                raise InputError(f"video not found: {video}")
            src, frames, _, _ = _trimmed(Path(video), tmp, int(max_frames))
            name = Path(video).name
        dst = tmp / "output.mkv"
        res = stabilize(src, dst, preset=preset, codec="ffv1", **options)
        out = {"clip": name, "frames": frames, "preset": preset, "options": dict(options),
               "measured_in": hf_jitter_of_video(src), "measured_out": hf_jitter_of_video(dst)}
    if clip is not None:
        W = np.asarray(res.plan.correction, np.float64)
        out["exact_in"] = path_jitter(clip.jitter, clip.size, ends="linear")
        out["exact_out"] = path_jitter(W @ clip.jitter, clip.size, ends="linear")
    for k in ("exact", "measured"):
        if f"{k}_in" in out:
            a = out[f"{k}_in"] if k == "exact" else out[f"{k}_in"]["hf_jitter_px"]
            b = out[f"{k}_out"] if k == "exact" else out[f"{k}_out"]["hf_jitter_px"]
            out[f"{k}_removed"] = (1.0 - b / a) if a > 0 else float("nan")
    out["channels"] = dict(Counter(r.channel or "?" for r in res.reports))
    out["fallbacks"] = sum(1 for r in res.reports if r.fell_back)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def format_lowlight(rows: list[dict]) -> str:
    """One table row per run: HF jitter in -> out (px) and the share removed."""
    head = ["clip", "frames", "exact in", "exact out", "removed", "measured in", "measured out", "removed",
            "unregistered pairs in/out", "fallbacks", "channels"]
    body = []
    for r in rows:
        def pct(x):
            return "-" if x is None or not math.isfinite(x) else f"{100 * x:.0f} %"

        ex_in = f"{r['exact_in']:.2f}" if "exact_in" in r else "-"
        ex_out = f"{r['exact_out']:.2f}" if "exact_out" in r else "-"
        body.append([r["clip"], str(r["frames"]), ex_in, ex_out, pct(r.get("exact_removed")),
                     f"{r['measured_in']['hf_jitter_px']:.2f}", f"{r['measured_out']['hf_jitter_px']:.2f}",
                     pct(r.get("measured_removed")),
                     f"{r['measured_in']['failed_pairs']}/{r['measured_out']['failed_pairs']}",
                     str(r["fallbacks"]), ", ".join(f"{k} {v}" for k, v in sorted(r["channels"].items()))])
    widths = [max(len(x[i]) for x in body + [head]) for i in range(len(head))]
    line = lambda v: "  ".join(s.rjust(wd) if i else s.ljust(wd) for i, (s, wd) in enumerate(zip(v, widths)))
    out = ["high-frequency jitter (px, cut-off 15 frames), input -> output; exact: from the ground truth; "
           "measured: no-reference, from the frames",
           line(head), "  ".join("-" * wd for wd in widths)] + [line(b) for b in body]
    return "\n".join(out)
