"""``steadyframe bench accuracy``: the comparative study's ground-truth motion-accuracy protocol.

Protocol (the comparative study, sections 5.1-5.3)
=====================================
* **Transforms.** Two experiments per image, shaped like the seed's tables:

  - *translation*: the seven pairs ``(Tx_i, Ty_i)`` with ``theta = 0``, where
    ``Tx = {2.5, 5, -7.5, 10, -12.5, 70, -50}`` and
    ``Ty = {1.5, 3, 5, 10, -12, 50, -70}`` px (the seed's Tables 5.1(a-c),
    5.2(a-c), 5.3 and 5.4(a) list ``GT Tx`` and ``GT Ty`` in the same
    column, i.e. applied together; its Figure 5.2 shows ``tx = 70, ty = 50``);
  - *rotation*: the seven angles ``theta = {2.5, -5, 7.5, -10, 12.5, -15, 45}``
    degrees with no translation (Tables 5.1(d), 5.2(d), 5.4(b)).

  ``design="separate"`` instead runs Tx alone, Ty alone and theta alone
  (21 transforms per image).
* **Convention** (ground truth and estimates alike, no sign flips): the rigid
  motion maps points of the first image onto the second, in x-y pixel
  coordinates with pixel centres at integers and y pointing down,
  ``x' = R(theta) (x - c) + c + (Tx, Ty)`` with ``c = ((W-1)/2, (H-1)/2)`` the
  image centre and ``R(theta) = [[cos, -sin], [sin, cos]]`` (the seed's
  ``x' = x cos - y sin + Tx``).  A positive Tx moves the content to the right,
  a positive Ty moves it down, a positive theta turns it clockwise on screen
  (from +x towards +y).  An estimated 3x3 matrix ``M`` gives
  ``theta = atan2(M[1,0], M[0,0])`` and ``(Tx, Ty) = M c - c``.
* **Image pair.** Each photograph is resized once (aspect kept) into a canvas
  large enough that the first view and every transformed view lie inside it
  (no border, nothing reflected or black); the first image is the central
  ``W x H`` crop (an exact copy, integer offset), the second the canvas warped
  by the ground-truth motion (``cv2.warpAffine``, bilinear).  Optional Gaussian
  sensor noise (``noise`` sigma, grey levels) is added to both, seeded per run.
* **Estimation.** The engine's :class:`~steadyframe.analysis.MotionAnalyzer`,
  on the first then the second image: channel by name, model ``rigid``,
  estimator ``rigid2pt`` (the comparative study: k = 20 two-point samples, 2.5 px), FLANN
  matching with Lowe ratio 0.7 (the comparative study), full-resolution analysis
  (``scale = 1``), fallback disabled (``identity``).  A run *fails* when the
  channel's own fit failed (too few correspondences or inliers, implausible
  motion); failures are counted and never averaged as errors.
* **Protocols.** ``improved`` (the default) uses every match, refines each
  by the channel's Lucas-Kanade step and counts a wrong fit (corner error over
  :data:`GROSS_PX`) as a failure; ``published`` reproduces the study as
  published: the best 100 matches by descriptor distance (Top-N), no
  refinement, and wrong fits averaged with the others.
* **Runs.** ``runs`` repetitions with RNG seeds ``seed + run`` (RANSAC
  sampling; and the noise when ``noise > 0``).  Errors are ``|est - gt|``;
  statistics are mean and (population) standard deviation over the
  successful runs (and transforms, images) of a cell.
* **Feature density class** of an image: the number of keypoints that
  OpenCV's SIFT with default parameters (``cv2.SIFT_create()``, unlimited
  count) detects on the grey first image, at the bench size (640x480 by
  default): ``high`` > 500, ``medium`` 200-500, ``low`` < 200.

Default images (SIFT counts at 640x480, classes as computed)
------------------------------------------------------------
``high``: astronaut (~1210), camera (~1340); ``medium``: brick (~420),
coffee blurred (sigma 1 px, ~360); ``low``: moon (~110), astronaut blurred
(sigma 3 px) at half contrast (~110).  Only brick is medium among the
photographs shipped with scikit-image and only moon, text, retina and cell
are low, so one image per class of these two is a degraded (blurred,
contrast-reduced) version of a photograph, applied to the whole canvas before
both images are cut.  :func:`classify` computes the class every time.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np

from ..types import FitStatus, InputError, OptionError, OutputError

__all__ = [
    "TX", "TY", "THETA", "DENSITY_CLASSES", "DEFAULT_IMAGES", "SEED001", "BenchImage", "Transform",
    "transforms", "rigid_matrix", "decompose", "density_count", "density_class", "classify",
    "make_pair", "load_bench_image", "run_accuracy", "summarize", "format_report", "write_plots",
]

#: the comparative study's ground-truth values (px, px, degrees), in the seed's order.
TX = (2.5, 5.0, -7.5, 10.0, -12.5, 70.0, -50.0)
TY = (1.5, 3.0, 5.0, 10.0, -12.0, 50.0, -70.0)
THETA = (2.5, -5.0, 7.5, -10.0, 12.5, -15.0, 45.0)

#: Feature-density classes (SIFT keypoints on the first image): [lo, hi).
DENSITY_CLASSES = {"high": (501, math.inf), "medium": (200, 501), "low": (0, 200)}
CLASS_ORDER = ("high", "medium", "low")

#: (photo, blur sigma px, contrast factor) of the default image set.
DEFAULT_IMAGES: tuple[tuple[str, float, float], ...] = (
    ("astronaut", 0.0, 1.0),
    ("camera", 0.0, 1.0),
    ("brick", 0.0, 1.0),
    ("coffee", 1.0, 1.0),
    ("moon", 0.0, 1.0),
    ("astronaut", 3.0, 0.5),
)

#: the comparative study's reported figures, for the side-by-side printout.  ``text``:
#: mean |error| per detector as stated in the seed's prose for high and medium
#: density (Tx px, Ty px, theta deg; the high-density theta is from the
#: rotation experiment, Table 5.1(d) prose; ORB's high-density translation is
#: one figure for Tx and Ty); the low class is only reported averaged over
#: the detectors (Table 5.3).  ``table_5_4``: the per-sample class averages of
#: Tables 5.4(a)/(b) (n = 10 images per class).  The seed's Table 5.4(b) low
#: row repeats the Tx errors of 5.4(a) (and its header lists the Tx values),
#: so no low-density rotation figure is usable: None.  The seed's prose
#: averages do not all match its own tables (e.g. AKAZE medium Tx: prose
#: 0.052, Table 5.2(a) mean 0.005), and its tables carry sign inversions.
SEED001 = {
    "text": {
        "high": {"akaze": (0.008, 0.004, 0.0015), "orb": (0.067, 0.067, 0.0032),
                 "sift": (0.010, 0.008, 0.0018)},
        "medium": {"akaze": (0.052, 0.047, 0.0055), "orb": (0.124, 0.212, 0.023),
                   "sift": (0.054, 0.047, 0.031)},
        "low": {"average": (1.6125, 1.4440, None)},
    },
    "table_5_4": {
        "high": {"tx": (0.0263, 0.0109, 0.0479, 0.0026, 0.0538, 0.0054, 0.0093),
                 "ty": (0.0295, 0.0131, 0.0392, 0.0050, 0.0259, 0.0160, 0.0254),
                 "theta": (0.0007, 0.0005, 0.0034, 0.0008, 0.0024, 0.0004, 0.0000)},
        "medium": {"tx": (0.0328, 0.0125, 0.1266, 0.01696, 0.0781, 0.0616, 0.0029),
                   "ty": (0.1203, 0.0143, 0.1858, 0.0093, 0.0878, 0.1193, 0.0306),
                   "theta": (0.0047, 0.0208, 0.0052, 0.0119, 0.0101, 0.0124, 0.0086)},
        "low": {"tx": (0.7896, 2.7467, 0.2749, 0.0037, 3.4505, 1.9741, 2.0481),
                "ty": (0.6436, 2.9589, 0.2726, 0.4217, 0.0132, 2.4452, 3.3528),
                "theta": None},
    },
}

#: A fit whose largest image-corner error against the ground truth exceeds
#: this (px) is a *wrong* fit: counted as a failure (``ok`` False, status
#: ``"wrong"``), never averaged as an error (a tracker locked onto the wrong
#: texture period, say).
GROSS_PX = 5.0

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm")


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class Transform:
    """One ground-truth rigid motion: ``experiment`` in {translation, rotation, tx, ty}, ``sample`` 1..7."""

    experiment: str
    sample: int
    tx: float
    ty: float
    theta: float


def transforms(design: str = "paired") -> list[Transform]:
    """The protocol's transforms: ``paired`` (the comparative study's tables) or ``separate``."""
    if design == "paired":
        out = [Transform("translation", i + 1, tx, ty, 0.0) for i, (tx, ty) in enumerate(zip(TX, TY))]
    elif design == "separate":
        out = [Transform("tx", i + 1, tx, 0.0, 0.0) for i, tx in enumerate(TX)]
        out += [Transform("ty", i + 1, 0.0, ty, 0.0) for i, ty in enumerate(TY)]
    else:
        raise OptionError(f"unknown design {design!r}; choose paired or separate")
    return out + [Transform("rotation", i + 1, 0.0, 0.0, th) for i, th in enumerate(THETA)]


def rigid_matrix(tx: float, ty: float, theta_deg: float, size: tuple[int, int]) -> np.ndarray:
    """3x3 motion: rotation by ``theta_deg`` about the image centre, then ``(tx, ty)``."""
    w, h = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    a = math.radians(theta_deg)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    M = np.eye(3)
    M[:2, :2] = R
    M[:2, 2] = c - R @ c + np.array([tx, ty])
    return M


def decompose(M: np.ndarray, size: tuple[int, int]) -> tuple[float, float, float]:
    """``(tx, ty, theta_deg)`` of a motion in the convention of :func:`rigid_matrix`."""
    M = np.asarray(M, np.float64)
    M = M / M[2, 2]
    w, h = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = M @ c
    t = p[:2] / p[2] - c[:2]
    return float(t[0]), float(t[1]), float(math.degrees(math.atan2(M[1, 0], M[0, 0])))


# --------------------------------------------------------------------------- images


@dataclass(eq=False)
class BenchImage:
    """A photograph prepared for the bench: its canvas and the first image."""

    name: str
    canvas: np.ndarray = field(repr=False)     # BGR, parity of the frame size
    first: np.ndarray = field(repr=False)      # BGR (H, W, 3)
    offset: tuple[int, int] = (0, 0)           # canvas -> frame: x_f = x_c - offset
    count: int = 0
    density_class: str = ""
    source: str = ""

    @property
    def size(self) -> tuple[int, int]:
        return self.first.shape[1], self.first.shape[0]


def _extent(size, tfs: Sequence[Transform]) -> tuple[float, float]:
    """Half-extent (x, y) around the centre that every view needs."""
    w, h = size
    corners = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [w - 0.5, h - 0.5, 1], [-0.5, h - 0.5, 1]]).T
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    ex = np.array([w / 2.0, h / 2.0])
    for t in tfs:
        q = np.linalg.inv(rigid_matrix(t.tx, t.ty, t.theta, size)) @ corners
        ex = np.maximum(ex, np.abs(q[:2].T - c).max(axis=0))
    return float(ex[0]), float(ex[1])


def density_count(gray_or_bgr: np.ndarray) -> int:
    """Keypoints found by default-parameter OpenCV SIFT (the density measure)."""
    g = gray_or_bgr if gray_or_bgr.ndim == 2 else cv2.cvtColor(gray_or_bgr, cv2.COLOR_BGR2GRAY)
    return len(cv2.SIFT_create().detect(g, None))


def density_class(count: int) -> str:
    """``high`` (> 500), ``medium`` (200-500) or ``low`` (< 200)."""
    for name, (lo, hi) in DENSITY_CLASSES.items():
        if lo <= count < hi:
            return name
    return "low"


def classify(image: np.ndarray) -> tuple[int, str]:
    """(SIFT count, density class) of an image."""
    n = density_count(image)
    return n, density_class(n)


def _degrade(img: np.ndarray, blur: float, contrast: float) -> np.ndarray:
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if contrast != 1.0:
        f = img.astype(np.float32)
        m = f.reshape(-1, f.shape[-1]).mean(axis=0)
        img = np.clip((f - m) * contrast + m + 0.5, 0, 255).astype(np.uint8)
    return img


def image_label(photo: str, blur: float = 0.0, contrast: float = 1.0) -> str:
    """``coffee``, ``coffee~blur1`` or ``astronaut~blur3~contrast0.5``."""
    s = Path(photo).stem if os.sep in photo or "/" in photo else photo
    if blur > 0:
        s += f"~blur{blur:g}"
    if contrast != 1.0:
        s += f"~contrast{contrast:g}"
    return s


def load_bench_image(photo: str, size=(640, 480), tfs: Sequence[Transform] | None = None, *,
                     blur: float = 0.0, contrast: float = 1.0, name: str | None = None) -> BenchImage:
    """Canvas and first image of ``photo`` (a scikit-image name or a path)."""
    from .photos import load_photo

    w, h = size
    tfs = transforms("paired") + transforms("separate") if tfs is None else tfs
    ex, ey = _extent(size, tfs)
    need_w, need_h = 2 * ex + 6, 2 * ey + 6
    img = load_photo(photo)
    ph, pw = img.shape[:2]
    s = max(need_w / pw, need_h / ph)
    rw, rh = int(math.ceil(pw * s)), int(math.ceil(ph * s))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_CUBIC
    canvas = cv2.resize(img, (rw, rh), interpolation=interp)
    # crop to the needed extent with the parity of the frame, so the first
    # image is an integer-offset copy
    cw = min(rw, int(math.ceil(need_w)) + 2)
    chh = min(rh, int(math.ceil(need_h)) + 2)
    cw -= (cw - w) % 2
    chh -= (chh - h) % 2
    x0, y0 = (rw - cw) // 2, (rh - chh) // 2
    canvas = np.ascontiguousarray(canvas[y0:y0 + chh, x0:x0 + cw])
    canvas = _degrade(canvas, blur, contrast)
    ox, oy = (cw - w) // 2, (chh - h) // 2
    first = np.ascontiguousarray(canvas[oy:oy + h, ox:ox + w])
    n, cls = classify(first)
    return BenchImage(name or image_label(photo, blur, contrast), canvas, first, (ox, oy), n, cls, str(photo))


def make_pair(img: BenchImage, t: Transform, *, noise: float = 0.0,
              rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(first, second) BGR images: second = first moved by ``t`` (cut from the canvas)."""
    w, h = img.size
    V = np.eye(3)
    V[:2, 2] = [-img.offset[0], -img.offset[1]]
    G = rigid_matrix(t.tx, t.ty, t.theta, (w, h)) @ V
    second = cv2.warpAffine(img.canvas, np.ascontiguousarray(G[:2]), (w, h), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REFLECT_101)
    first = img.first
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        first = np.clip(first + rng.normal(0, noise, first.shape), 0, 255).astype(np.uint8)
        second = np.clip(second + rng.normal(0, noise, second.shape), 0, 255).astype(np.uint8)
    return first, second


def default_images(size=(640, 480), tfs=None) -> list[BenchImage]:
    return [load_bench_image(p, size, tfs, blur=b, contrast=c) for p, b, c in DEFAULT_IMAGES]


def images_from_dir(folder: str | os.PathLike, size=(640, 480), tfs=None) -> list[BenchImage]:
    """Every image file in ``folder`` (sorted), classified by its own count."""
    d = Path(folder).expanduser()
    if not d.is_dir():
        raise InputError(f"image folder not found: {folder}")
    files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
    return [load_bench_image(str(p), size, tfs, name=p.name) for p in files]


# --------------------------------------------------------------------------- running


#: ``protocol`` values: ``improved`` (the default: all matches, each match
#: refined by the channel's Lucas-Kanade step, wrong fits counted as failures)
#: and ``published`` (the comparative study as published: the best
#: :data:`PUBLISHED_TOP_N` matches by distance, no refinement, wrong fits
#: averaged with the rest).
PROTOCOLS = ("improved", "published")
PUBLISHED_TOP_N = 100


def _config(channel, estimator, seed, matcher, ratio, protocol="improved"):
    from ..config import build_config

    cfg = build_config("default", channel=channel, model="rigid", estimator=estimator, seed=seed,
                       scale=1.0, matcher=matcher, ratio=ratio, fallback="identity",
                       threshold=2.5 if estimator == "rigid2pt" else 2.0,
                       top_n=PUBLISHED_TOP_N if protocol == "published" else None)
    if estimator == "rigid2pt":
        cfg = replace(cfg, fit=replace(cfg.fit, iterations=20))
    return cfg


def _without_refinement(channel) -> None:
    """Switch off the Lucas-Kanade match refinement of ``channel`` (and, for ``auto``,
    of every channel it may choose)."""
    if hasattr(channel, "refine_window"):
        channel.refine_window = 0
    if hasattr(channel, "available") and hasattr(channel, "_get"):
        for name in channel.available():
            sub = channel._get(name)
            if sub is not None and hasattr(sub, "refine_window"):
                sub.refine_window = 0


def estimate(first: np.ndarray, second: np.ndarray, channel: str, *, estimator: str = "rigid2pt",
             seed: int = 0, matcher: str = "flann", ratio: float = 0.7, protocol: str = "improved") -> dict:
    """Motion first -> second by the engine's analyzer: est_tx/ty/theta, ok, status, inliers,
    and ``channel_used`` (the channel that gave the motion; for ``auto``, the one it chose)."""
    from ..analysis import MotionAnalyzer

    h, w = first.shape[:2]
    an = MotionAnalyzer(_config(channel, estimator, seed, matcher, ratio, protocol), w, h)
    if protocol == "published":
        _without_refinement(an.channel)
    an.analyze(first, 0)
    rep = an.analyze(second, 1)
    ok = rep.status == FitStatus.OK
    out = {"ok": bool(ok), "status": rep.status.value, "n_keypoints": int(rep.n_keypoints),
           "n_matches": int(rep.n_matches), "n_inliers": int(rep.n_inliers),
           "channel_used": rep.channel or channel}
    if ok:
        tx, ty, th = decompose(rep.motion, (w, h))
        out.update(est_tx=tx, est_ty=ty, est_theta=th)
    else:
        out.update(est_tx=None, est_ty=None, est_theta=None, reason=rep.reason)
    return out


def _corner_error(a: np.ndarray, b: np.ndarray, size) -> float:
    w, h = size
    p = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1]], float).T
    return float(np.hypot(*((a @ p)[:2] - (b @ p)[:2])).max())


def run_accuracy(images: Sequence[BenchImage] | None = None, channels: Sequence[str] | None = None, *,
                 runs: int = 5, seed: int = 0, design: str = "paired", estimator: str = "rigid2pt",
                 matcher: str = "flann", ratio: float = 0.7, noise: float = 0.0, size=(640, 480),
                 progress: Callable[[int, int], None] | None = None, protocol: str = "improved") -> dict:
    """Run the protocol; returns ``{"records", "summary", "images", "settings"}``.

    ``protocol`` is one of :data:`PROTOCOLS`: ``published`` keeps the best 100
    matches, turns the match refinement off and averages wrong fits (corner
    error over :data:`GROSS_PX`) with the others, as the comparative study did;
    ``improved`` counts wrong fits as failures.  Either way each record says
    whether its fit was ``gross``.
    """
    from ..features import CHANNELS
    from ..motion import ESTIMATORS

    if isinstance(runs, bool) or int(runs) != runs or not 1 <= runs <= 1000:
        raise OptionError(f"runs must be 1..1000, got {runs!r}")
    if not (math.isfinite(noise) and 0 <= noise <= 100):
        raise OptionError(f"noise must be 0..100 grey levels, got {noise!r}")
    if protocol not in PROTOCOLS:
        raise OptionError(f"unknown protocol {protocol!r}; choose one of: {', '.join(PROTOCOLS)}")
    if estimator not in ESTIMATORS:
        raise OptionError(f"unknown estimator {estimator!r}; choose one of: {', '.join(ESTIMATORS.names())}")
    skipped = {}
    if not channels:
        # every registered channel that can be built here (e.g. one whose
        # model weights are not installed is skipped, and said so)
        from ..config import ChannelConfig
        from ..features import make_channel

        channels = []
        for c in CHANNELS.names():
            try:
                make_channel(ChannelConfig(name=c))
                channels.append(c)
            except OptionError as exc:
                skipped[c] = str(exc)
    channels = list(channels)
    for c in channels:
        if c not in CHANNELS:
            raise OptionError(f"unknown channel {c!r}; choose one of: {', '.join(CHANNELS.names())}")
    tfs = transforms(design)
    if images is None:
        images = default_images(size, tfs)
    t0 = time.perf_counter()
    records = []
    total = len(images) * len(channels) * len(tfs) * runs
    done = 0
    for img in images:
        for ch in channels:
            for t in tfs:
                for r in range(runs):
                    rs = seed + r
                    rng = np.random.default_rng([rs, 0xACC]) if noise > 0 else None
                    a, b = make_pair(img, t, noise=noise, rng=rng)
                    e = estimate(a, b, ch, estimator=estimator, seed=rs, matcher=matcher, ratio=ratio,
                                 protocol=protocol)
                    rec = {"channel": ch, "image": img.name, "density_class": img.density_class,
                           "experiment": t.experiment, "sample": t.sample, "run": r, "seed": rs,
                           "gt_tx": t.tx, "gt_ty": t.ty, "gt_theta": t.theta, **e}
                    if e["ok"]:
                        gt = rigid_matrix(t.tx, t.ty, t.theta, img.size)
                        est = rigid_matrix(e["est_tx"], e["est_ty"], e["est_theta"], img.size)
                        rec["corner_err_px"] = _corner_error(est, gt, img.size)
                        rec["gross"] = rec["corner_err_px"] > GROSS_PX
                        if rec["gross"] and protocol != "published":
                            rec["ok"], rec["status"] = False, "wrong"
                    if e["est_tx"] is not None:
                        rec["err_tx"] = abs(e["est_tx"] - t.tx)
                        rec["err_ty"] = abs(e["est_ty"] - t.ty)
                        rec["err_theta"] = abs(e["est_theta"] - t.theta)
                    records.append(rec)
                    done += 1
                    if progress:
                        progress(done, total)
    settings = {"protocol": protocol, "design": design, "runs": runs, "seed": seed, "estimator": estimator, "model": "rigid",
                "matcher": matcher, "ratio": ratio, "noise": noise, "size": list(size),
                "channels": channels, "skipped_channels": skipped, "seconds": round(time.perf_counter() - t0, 2),
                "density_measure": "cv2.SIFT_create() default keypoint count on the grey first image",
                "density_classes": {"high": "> 500", "medium": "200-500", "low": "< 200"}}
    imgs = [{"image": i.name, "source": i.source, "sift_count": i.count, "density_class": i.density_class}
            for i in images]
    return {"records": records, "summary": summarize(records, channels), "images": imgs,
            "settings": settings, "seed001": SEED001}


# --------------------------------------------------------------------------- statistics


def _stats(vals) -> dict:
    v = np.asarray([x for x in vals if x is not None], np.float64)
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def _quantity_of(exp: str) -> tuple[str, ...]:
    return {"translation": ("tx", "ty"), "tx": ("tx",), "ty": ("ty",), "rotation": ("theta",)}[exp]


def _used(records) -> dict:
    """How many estimations each channel gave (``auto`` records the one it chose)."""
    out: dict = {}
    for r in records:
        k = r.get("channel_used") or r["channel"]
        out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items()))


def summarize(records: Sequence[dict], channels: Sequence[str] | None = None) -> dict:
    """Per (class, channel): mean/std |error| of tx, ty (translation experiments) and theta
    (rotation experiment), runs and failures; plus per-sample cells for the tables."""
    channels = list(channels) if channels else sorted({r["channel"] for r in records})
    classes = [c for c in CLASS_ORDER if any(r["density_class"] == c for r in records)]
    out: dict = {"by_class": {}, "cells": []}
    for cls in classes:
        rc = [r for r in records if r["density_class"] == cls]
        out["by_class"][cls] = {}
        for ch in channels:
            rr = [r for r in rc if r["channel"] == ch]
            tr = [r for r in rr if r["experiment"] in ("translation", "tx")]
            ty_ = [r for r in rr if r["experiment"] in ("translation", "ty")]
            ro = [r for r in rr if r["experiment"] == "rotation"]
            d = {"runs": len(rr), "failures": sum(not r["ok"] for r in rr),
                 "failures_translation": sum(not r["ok"] for r in rr if r["experiment"] != "rotation"),
                 "failures_rotation": sum(not r["ok"] for r in ro),
                 "wrong": sum(bool(r.get("gross")) for r in rr),
                 "used": _used(rr),
                 "tx": _stats(r.get("err_tx") for r in tr if r["ok"]),
                 "ty": _stats(r.get("err_ty") for r in ty_ if r["ok"]),
                 "theta": _stats(r.get("err_theta") for r in ro if r["ok"]),
                 "theta_in_translation": _stats(r.get("err_theta") for r in tr if r["ok"]),
                 "images": sorted({r["image"] for r in rr})}
            out["by_class"][cls][ch] = d
        # per-sample cells (rows of the seed-shaped tables)
        for ch in channels:
            for exp in sorted({r["experiment"] for r in rc}):
                for s in sorted({r["sample"] for r in rc if r["experiment"] == exp}):
                    rr = [r for r in rc if r["channel"] == ch and r["experiment"] == exp and r["sample"] == s]
                    if not rr:
                        continue
                    cell = {"density_class": cls, "channel": ch, "experiment": exp, "sample": s,
                            "gt_tx": rr[0]["gt_tx"], "gt_ty": rr[0]["gt_ty"], "gt_theta": rr[0]["gt_theta"],
                            "runs": len(rr), "failures": sum(not r["ok"] for r in rr)}
                    cell["wrong"] = sum(bool(r.get("gross")) for r in rr)
                    for q in ("tx", "ty", "theta"):
                        cell[f"est_{q}"] = _stats(r.get(f"est_{q}") for r in rr if r["ok"])
                        cell[f"err_{q}"] = _stats(r.get(f"err_{q}") for r in rr if r["ok"])
                    out["cells"].append(cell)
    return out


# --------------------------------------------------------------------------- printing


def _f(x, nd=4):
    return "-" if x is None else f"{x:.{nd}f}"


def _pm(st, nd=3):
    if st["mean"] is None:
        return "fail"
    return f"{st['mean']:.{nd}f}±{st['std']:.{nd}f}"


def _cell(summary, cls, ch, exp, s):
    for c in summary["cells"]:
        if (c["density_class"], c["channel"], c["experiment"], c["sample"]) == (cls, ch, exp, s):
            return c
    return None


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    line = lambda r: "  ".join(str(v).rjust(w) if i else str(v).ljust(w) for i, (v, w) in enumerate(zip(r, widths)))
    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), sep] + [line(r) for r in rows])


def format_report(result: dict) -> str:
    """Seed-001-shaped tables: per density class a translation table (Tables 5.1-5.3) and a
    rotation table (5.1(d), 5.2(d)); then the class averages (Table 5.4) beside the seed's,
    and a summary per channel and class."""
    summ, st = result["summary"], result["settings"]
    chans = st["channels"]
    out = []
    out.append(f"steadyframe bench accuracy: the comparative study's protocol, {st['runs']} run(s), estimator "
               f"{st['estimator']} (rigid), {st['matcher']} ratio {st['ratio']}, "
               f"{st['size'][0]}x{st['size'][1]}, design {st['design']}, noise {st['noise']}")
    if st.get("protocol") == "published":
        out.append(f"protocol published: best {PUBLISHED_TOP_N} matches, no Lucas-Kanade refinement; wrong fits "
                   f"(corner error > {GROSS_PX:g} px) are averaged with the rest")
        out.append("cells: mean estimate, and mean |error| ± std over images x runs with a fit; 'fail' = runs "
                   "with no fit")
    else:
        out.append("protocol improved: all matches, refined; cells: mean estimate, and mean |error| ± std over "
                   f"images x successful runs; 'fail' = runs with no fit or a wrong fit (corner error > "
                   f"{GROSS_PX:g} px), never averaged")
    for c, why in st.get("skipped_channels", {}).items():
        out.append(f"channel {c} skipped: {why}")
    out.append("images (SIFT keypoints on the first image -> class):")
    for i in result["images"]:
        out.append(f"  {i['image']:<28} {i['sift_count']:5d}  {i['density_class']}")
    exps = sorted({c["experiment"] for c in summ["cells"]}, key=["translation", "tx", "ty", "rotation"].index)
    for cls in summ["by_class"]:
        imgs = sorted({n for ch in chans for n in summ["by_class"][cls][ch]["images"]})
        for exp in exps:
            samples = sorted({c["sample"] for c in summ["cells"] if c["experiment"] == exp
                              and c["density_class"] == cls})
            if not samples:
                continue
            any_c = [_cell(summ, cls, chans[0], exp, s) for s in samples]
            qs = _quantity_of(exp)
            title = {"translation": "translation (Tx, Ty together, theta = 0)", "tx": "Tx alone",
                     "ty": "Ty alone", "rotation": "rotation (theta alone)"}[exp]
            out.append("")
            out.append(f"[{cls}-feature images: {', '.join(imgs)}] {title}  (cf. the study's Tables "
                       f"{ {'high': '5.1', 'medium': '5.2', 'low': '5.3'}[cls] })")
            header = ["", ""] + [str(s) for s in samples]
            rows = []
            if exp in ("translation", "tx", "ty"):
                rows.append(["GT Tx", ""] + [f"{c['gt_tx']:g}" for c in any_c])
                rows.append(["GT Ty", ""] + [f"{c['gt_ty']:g}" for c in any_c])
            else:
                rows.append(["GT theta (deg)", ""] + [f"{c['gt_theta']:g}" for c in any_c])
            for ch in chans:
                cells = [_cell(summ, cls, ch, exp, s) for s in samples]
                show = list(qs) + (["theta"] if exp != "rotation" else [])
                for q in show:
                    lab = {"tx": "Tx", "ty": "Ty", "theta": "theta"}[q]
                    rows.append([ch, f"est {lab}"] + [_f(c[f"est_{q}"]["mean"]) for c in cells])
                    if q in qs:
                        rows.append(["", f"|err {lab}|"] + [_pm(c[f"err_{q}"]) for c in cells])
                if any(c["failures"] for c in cells):
                    rows.append(["", "fail"] + [f"{c['failures']}/{c['runs']}" for c in cells])
            out.append(_table(rows, header))
    # Table 5.4 shape: class averages over channels per sample, with the seed beside
    out.append("")
    out.append("mean |error| over channels per sample, ours / the study's Table 5.4 ('study': n=10 images/class)")
    header = ["class", "qty"] + [str(s + 1) for s in range(7)]
    rows = []
    for cls in summ["by_class"]:
        for q, exp in (("tx", "translation"), ("ty", "translation"), ("theta", "rotation")):
            if exp == "translation" and "translation" not in exps:
                exp = q
            vals = []
            for s in range(1, 8):
                errs = [r.get(f"err_{q}") for r in result["records"]
                        if r["density_class"] == cls and r["experiment"] == exp and r["sample"] == s and r["ok"]]
                vals.append(float(np.mean(errs)) if errs else None)
            seed = SEED001["table_5_4"][cls][q]
            rows.append([cls, f"{q} ours"] + [_f(v) for v in vals])
            rows.append(["", f"{q} study"] + ([_f(v) for v in seed] if seed else ["n/a"] * 7))
    out.append(_table(rows, header))
    # summary per channel and class
    out.append("")
    out.append("summary: mean |error| ± std (Tx, Ty px over translations; theta deg over rotations), "
               "failures / runs; the study's stated averages beside")
    header = ["class", "channel", "|err Tx| px", "|err Ty| px", "|err theta| deg", "fail",
              "study Tx", "study Ty", "study theta"]
    rows = []
    for cls, per in summ["by_class"].items():
        for ch in chans:
            d = per[ch]
            sd = SEED001["text"][cls].get(ch) or (SEED001["text"][cls].get("average") if ch in ("akaze", "orb", "sift")
                                                  else None)
            rows.append([cls, ch, _pm(d["tx"], 4), _pm(d["ty"], 4), _pm(d["theta"], 4),
                         f"{d['failures']}/{d['runs']}"]
                        + ([_f(v, 4) for v in sd] if sd else ["-", "-", "-"]))
    out.append(_table(rows, header))
    out.append("")
    out.append(solved_table(result))
    out.append(f"({len(result['records'])} estimations in {st['seconds']} s; the study's low class: "
               f"averaged over its detectors only)")
    return "\n".join(out)


def solved_table(result: dict) -> str:
    """Per channel over every image: cases solved (a fit within the corner tolerance), wrong fits,
    mean |error| of Tx, Ty (translations) and theta (rotations), and the channels that gave the fits."""
    recs = result["records"]
    header = ["channel", "solved", "wrong", "mean |err Tx| px", "mean |err Ty| px", "mean |err theta| deg",
              "channels used"]
    rows = []
    for ch in result["settings"]["channels"]:
        rr = [r for r in recs if r["channel"] == ch]
        if not rr:
            continue
        solved = sum(1 for r in rr if r["ok"] and not r.get("gross"))
        wrong = sum(bool(r.get("gross")) for r in rr)
        ok = [r for r in rr if r["ok"]]
        tr = [r for r in ok if r["experiment"] != "rotation"]
        ro = [r for r in ok if r["experiment"] == "rotation"]
        tx = _stats(r.get("err_tx") for r in tr if r["experiment"] in ("translation", "tx"))
        ty = _stats(r.get("err_ty") for r in tr if r["experiment"] in ("translation", "ty"))
        th = _stats(r.get("err_theta") for r in ro)
        used = ", ".join(f"{k} {v}" for k, v in _used(ok).items()) or "-"
        rows.append([ch, f"{solved}/{len(rr)} ({100.0 * solved / len(rr):.0f} %)", str(wrong),
                     _f(tx["mean"]), _f(ty["mean"]), _f(th["mean"]), used])
    return "cases solved per channel, all images:\n" + _table(rows, header)


# --------------------------------------------------------------------------- plots


def write_plots(result: dict, folder: str | os.PathLike) -> dict:
    """Figures like the comparative study's 5.4/5.5 (per class: |error| per sample, one line per channel,
    panels Tx / Ty / theta), 5.6 (per class averaged over channels) and a bar chart of the
    summary.  Returns ``{name: path}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(folder)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {folder}: {e.strerror or e}") from None
    summ, chans = result["summary"], result["settings"]["channels"]
    recs = result["records"]
    sep = result["settings"]["design"] == "separate"
    qexp = {"tx": "tx" if sep else "translation", "ty": "ty" if sep else "translation", "theta": "rotation"}
    labels = {"tx": "|error Tx| (px)", "ty": "|error Ty| (px)", "theta": "|error θ| (deg)"}
    gts = {"tx": TX, "ty": TY, "theta": THETA}
    paths = {}

    def curve(cls, q, ch=None):
        vals = []
        for s in range(1, 8):
            e = [r[f"err_{q}"] for r in recs if r["density_class"] == cls and r["experiment"] == qexp[q]
                 and r["sample"] == s and r["ok"] and (ch is None or r["channel"] == ch)]
            vals.append(np.mean(e) if e else np.nan)
        return np.array(vals)

    fig_no = {"high": "5.4", "medium": "5.5", "low": "5.5b"}
    for cls in summ["by_class"]:
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
        for ax, q in zip(axes, ("tx", "ty", "theta")):
            for ch in chans:
                ax.plot(range(1, 8), curve(cls, q, ch), marker="o", label=ch)
            ax.set_xticks(range(1, 8))
            ax.set_xticklabels([f"{v:g}" for v in gts[q]])
            ax.set_xlabel("ground truth " + {"tx": "Tx (px)", "ty": "Ty (px)", "theta": "θ (deg)"}[q])
            ax.set_ylabel(labels[q])
            ax.set_yscale("symlog", linthresh=1e-3)
            ax.grid(alpha=0.3)
        axes[0].legend()
        fig.suptitle(f"{cls}-feature images: absolute error per channel (cf. the comparative study's Fig. {fig_no[cls]})")
        fig.tight_layout()
        p = d / f"accuracy_{cls}.png"
        fig.savefig(p, dpi=100)
        plt.close(fig)
        paths[f"accuracy_{cls}"] = str(p)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, q in zip(axes, ("tx", "ty", "theta")):
        for cls in summ["by_class"]:
            ax.plot(range(1, 8), curve(cls, q), marker="o", label=f"{cls} (ours)")
            seed = SEED001["table_5_4"][cls][q]
            if seed:
                ax.plot(range(1, 8), seed, ls="--", marker="x", alpha=0.6, label=f"{cls} (comparative study)")
        ax.set_xticks(range(1, 8))
        ax.set_xticklabels([f"{v:g}" for v in gts[q]])
        ax.set_ylabel(labels[q])
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("absolute error across feature-density classes, mean over channels (cf. the comparative study's Fig. 5.6)")
    fig.tight_layout()
    p = d / "accuracy_classes.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths["accuracy_classes"] = str(p)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    classes = list(summ["by_class"])
    x = np.arange(len(classes))
    wbar = 0.8 / max(1, len(chans))
    for ax, q in zip(axes, ("tx", "ty", "theta")):
        for k, ch in enumerate(chans):
            m = [summ["by_class"][c][ch][q]["mean"] for c in classes]
            s = [summ["by_class"][c][ch][q]["std"] for c in classes]
            m = [np.nan if v is None else v for v in m]
            s = [0 if v is None else v for v in s]
            ax.bar(x + (k - (len(chans) - 1) / 2) * wbar, m, wbar, yerr=s, capsize=3, label=ch)
        ax.set_xticks(x)
        ax.set_xticklabels(classes)
        ax.set_ylabel("mean " + labels[q])
        ax.set_yscale("log")
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend()
    fig.suptitle("mean absolute error ± std per channel and density class")
    fig.tight_layout()
    p = d / "accuracy_summary.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths["accuracy_summary"] = str(p)
    return paths
