"""Typed settings for every stage, and the named presets.

One frozen dataclass per stage, checked in ``__post_init__``.  A variant is
``dataclasses.replace(cfg, ...)``; :func:`build_config` turns flat keyword
options (as the command line and :func:`steadyframe.stabilize` take them) into
a :class:`Config`, starting from a preset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from .types import OptionError

__all__ = [
    "AnalysisConfig",
    "ChannelConfig",
    "FitConfig",
    "SmoothConfig",
    "RenderConfig",
    "Config",
    "PRESETS",
    "build_config",
    "with_options",
    "flat_options",
    "OPTIONS",
    "Option",
    "option_choices",
    "option_default",
]


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise OptionError(msg)


def _one_of(value: str, choices, what: str) -> None:
    if value not in choices:
        raise OptionError(f"unknown {what} {value!r}; choose one of: {', '.join(sorted(choices))}")


@dataclass(frozen=True)
class AnalysisConfig:
    """How the frame the estimator sees is prepared from the decoded frame.

    scale : float
        Analysis width / full width, in (0, 1]; ``0`` picks a scale so that the
        analysis frame's longer side is about ``target_width`` pixels.
    denoise : {"none", "gaussian", "median", "bilateral"}
    clahe : bool
        Contrast-limited adaptive histogram equalization before detection (low light).
    low_light : {"auto", "on", "off"}
        Low-light handling (stronger denoise, light sources masked, CLAHE, a
        more lenient fit): ``auto`` turns it on from the measured light level.
    """

    scale: float = 0.0
    target_width: int = 400
    denoise: str = "gaussian"
    clahe: bool = False
    clahe_clip: float = 3.0
    low_light: str = "auto"

    def __post_init__(self):
        _check(0.0 <= self.scale <= 1.0, f"analysis scale must be in (0, 1], got {self.scale}")
        _check(16 <= self.target_width <= 8192, f"analysis width must be 16..8192, got {self.target_width}")
        _one_of(self.denoise, {"none", "gaussian", "median", "bilateral"}, "denoise filter")
        _check(self.clahe_clip > 0, "clahe clip limit must be > 0")
        _one_of(self.low_light, {"auto", "on", "off"}, "low-light mode")


@dataclass(frozen=True)
class ChannelConfig:
    """Feature channel settings (shared by all channels; each reads what it needs).

    name : str
        Registered channel name: ``orb``, ``sift``, ``akaze``, ``klt`` ...
    max_keypoints : int
        Keypoints kept per frame after spreading.
    spread : {"grid", "anms", "none"}
        How keypoints are spread over the image (the mine-rescue paper's improved ORB).
    grid : (int, int)
        Grid cells (columns, rows) for ``spread="grid"``.
    matcher : {"bf", "flann"}
    ratio : float
        Lowe ratio (0 disables the ratio test).
    mutual : bool
        Keep only mutual nearest neighbours.
    top_n : int
        Keep the N best matches by distance (0 keeps all; the comparative study: 100).
    klt_min_tracks : int
        Re-detect corners when fewer tracks survive.
    klt_fb_threshold : float
        Forward-backward error limit, analysis pixels.
    border : int
        Border keypoint removal radius ``b`` (the mine-rescue paper §2.3 (1)), analysis
        pixels: keypoints closer than ``b`` to the frame edge are dropped by
        the descriptor channels (0 disables; KLT's corner mask keeps its own
        8 px margin).
    top_k : int
        Top-K selection (the mine-rescue paper §2.3 (2)): after border removal keep only the
        K highest-scoring keypoints, then spread as ``spread`` says (0 = off).
    nms : {"none", "fixed", "adaptive"}
        Non-maximum suppression of the detector's candidates before border
        removal (the mine-rescue paper §2.3 (3)): ``fixed`` drops a keypoint with a stronger
        one within Chebyshev distance ``nms_radius``; ``adaptive`` scales that
        radius per keypoint by the local texture and brightness and applies a
        dynamic score threshold (:func:`steadyframe.keypoints.nms_adaptive`).
    nms_radius : float
        Base NMS radius, analysis pixels.
    nms_threshold : float
        Dynamic threshold of adaptive NMS, as a fraction of the median
        candidate score (scaled down in low-texture regions); 0 disables.
    weights : str
        ``superpoint`` only: a state-dict file (MagicLeap ``superpoint_v1.pth``
        layout or one written by ``steadyframe.features.superpoint.train``;
        needs PyTorch) or an ``.onnx`` model (``python -m
        steadyframe.features.superpoint.export_onnx``); empty uses the model
        shipped with steadyframe.
    hybrid_interval : int
        ``superpoint`` only: when > 0, run the network on a keyframe every N
        frames and track its keypoints with KLT in between, re-anchoring early
        when tracking degrades (0 runs the network on every frame).
    deep_threshold : float
        ``superpoint`` only: heatmap probability a candidate keypoint must
        reach; 0 (the default) takes the threshold stored with the weights
        (calibrated by ``train.py``), else SuperPoint's 0.015.
    deep_width : int
        ``superpoint`` / ``aliked``: the network sees the analysis frame
        downscaled to at most this width (keypoints are mapped back); 0 is the
        channel's default: 256 px for ``superpoint``, the analysis width for ``aliked``.
    deep_runtime : {"onnx", "torch"}
        ``superpoint`` only: ``onnx`` (default) runs the shipped ONNX model in
        onnxruntime, no PyTorch needed (``pip install 'steadyframe[onnx]'``);
        ``torch`` runs it in PyTorch (``pip install 'steadyframe[deep]'``).
    """

    name: str = "klt"
    max_keypoints: int = 1000
    spread: str = "grid"
    grid: tuple[int, int] = (8, 6)
    matcher: str = "bf"
    ratio: float = 0.8
    mutual: bool = False
    top_n: int = 0
    klt_min_tracks: int = 150
    klt_fb_threshold: float = 1.0
    klt_window: int = 15
    klt_levels: int = 3
    quality: float = 0.01
    min_distance: int = 8
    border: int = 8
    top_k: int = 0
    nms: str = "none"
    nms_radius: float = 4.0
    nms_threshold: float = 0.1
    weights: str = ""
    hybrid_interval: int = 5
    deep_threshold: float = 0.0
    deep_width: int = 0
    deep_runtime: str = "onnx"

    def __post_init__(self):
        _check(not isinstance(self.border, bool) and isinstance(self.border, (int, float))
               and int(self.border) == self.border and 0 <= self.border <= 1000,
               f"border radius must be an integer 0..1000 px, got {self.border!r}")
        _check(not isinstance(self.top_k, bool) and isinstance(self.top_k, (int, float))
               and int(self.top_k) == self.top_k and 0 <= self.top_k <= 100_000,
               f"top-k must be an integer 0..100000 (0 = off), got {self.top_k!r}")
        _one_of(self.nms, {"none", "fixed", "adaptive"}, "NMS mode")
        _check(isinstance(self.nms_radius, (int, float)) and not isinstance(self.nms_radius, bool)
               and 0 < self.nms_radius <= 200, f"NMS radius must be in (0, 200] px, got {self.nms_radius!r}")
        _check(isinstance(self.nms_threshold, (int, float)) and not isinstance(self.nms_threshold, bool)
               and 0 <= self.nms_threshold <= 1,
               f"NMS threshold must be in [0, 1], got {self.nms_threshold!r}")
        _check(8 <= self.max_keypoints <= 100_000, f"max keypoints must be 8..100000, got {self.max_keypoints}")
        _one_of(self.spread, {"grid", "anms", "none"}, "keypoint spread")
        _one_of(self.matcher, {"bf", "flann"}, "matcher")
        _check(self.ratio == 0 or 0.3 <= self.ratio <= 1.0, f"ratio must be 0 or in [0.3, 1], got {self.ratio}")
        _check(self.top_n >= 0, f"top-n must be >= 0, got {self.top_n}")
        _check(len(self.grid) == 2 and min(self.grid) >= 1, f"grid must be two positive ints, got {self.grid}")
        _check(self.klt_fb_threshold > 0, "KLT forward-backward threshold must be > 0")
        _check(self.klt_window >= 5 and self.klt_levels >= 0, "KLT window must be >= 5 and levels >= 0")
        _check(isinstance(self.weights, str), f"weights must be a file path, got {self.weights!r}")
        _check(not isinstance(self.hybrid_interval, bool) and isinstance(self.hybrid_interval, int)
               and 0 <= self.hybrid_interval <= 10_000,
               f"hybrid interval must be an integer 0..10000 frames (0 = off), got {self.hybrid_interval!r}")
        _check(isinstance(self.deep_threshold, (int, float)) and 0 <= self.deep_threshold < 1,
               f"deep threshold must be in [0, 1) (0: from the weights), got {self.deep_threshold!r}")
        _check(not isinstance(self.deep_width, bool) and isinstance(self.deep_width, int)
               and (self.deep_width == 0 or 32 <= self.deep_width <= 8192),
               f"deep width must be 0 (the channel's default) or 32..8192 px, got {self.deep_width!r}")
        _check(self.deep_runtime in ("torch", "onnx"),
               f"unknown deep runtime {self.deep_runtime!r}; choose one of: onnx, torch")


@dataclass(frozen=True)
class FitConfig:
    """Motion model and robust estimator.

    model : {"translation", "rigid", "similarity", "affine", "homography"}
    estimator : {"ransac", "magsac", "rigid2pt", "acontrario", "lstsq"}
    threshold : float
        Inlier threshold in full-frame pixels (ignored by ``acontrario``).
    min_inliers : int
        Fewer inliers than this is a failed fit.
    min_inlier_ratio : float
        A fit supported by less than this fraction of the correspondences is a
        failed fit (a consensus found in noise, or a moving object taking over).
    reject_moving : float
        Drop correspondences whose residual from the background motion (the
        one motion supported over most of the frame, and consistent with the
        camera's recent motion) exceeds this many pixels before fitting; must
        stay below about 2/3 of moving objects' speed relative to the
        background, in px/frame; 0 disables.
    fallback : {"direct", "predict", "identity"}
        First fallback when features fail (direct alignment, then prediction,
        then identity follow in that order).
    max_shift : float
        A fit moving the image centre by more than this fraction of the frame
        diagonal is implausible and rejected.
    """

    model: str = "similarity"
    estimator: str = "ransac"
    threshold: float = 2.0
    min_inliers: int = 12
    min_inlier_ratio: float = 0.25
    iterations: int = 500
    confidence: float = 0.995
    reject_moving: float = 0.0
    fallback: str = "direct"
    max_shift: float = 0.25
    seed: int = 0

    def __post_init__(self):
        _one_of(self.model, {"translation", "rigid", "similarity", "affine", "homography"}, "motion model")
        _one_of(self.fallback, {"direct", "predict", "identity"}, "fallback")
        _check(0 < self.threshold <= 100, f"inlier threshold must be in (0, 100] px, got {self.threshold}")
        _check(self.min_inliers >= 2, f"min inliers must be >= 2, got {self.min_inliers}")
        _check(0 <= self.min_inlier_ratio < 1, f"min inlier ratio must be in [0, 1), got {self.min_inlier_ratio}")
        _check(1 <= self.iterations <= 100_000, f"iterations must be 1..100000, got {self.iterations}")
        _check(0 < self.confidence < 1, f"confidence must be in (0, 1), got {self.confidence}")
        _check(isinstance(self.reject_moving, (int, float)) and not isinstance(self.reject_moving, bool)
               and (self.reject_moving == 0 or 0.05 <= self.reject_moving <= 1000),
               f"moving-object threshold must be 0 (off) or 0.05..1000 px, got {self.reject_moving!r}")
        _check(0 < self.max_shift <= 2, "max shift must be in (0, 2]")


@dataclass(frozen=True)
class SmoothConfig:
    """Camera-path smoothing.

    method : str
        Registered smoother: ``gaussian``, ``kalman``, ``average``, ``median``,
        ``kalman-median``, ``lock``, ``none`` ...
    radius : int
        Strength, in frames (Gaussian sigma is ``radius / 2``; window ``2*radius+1``).
    lookahead : int or None
        Future frames the smoother may use; None is offline (the whole clip).
    crop_ratio : float
        ``l1`` only: the crop window keeps this fraction of each side (the
        output is zoomed by its inverse); 0 chooses it (offline: the least
        crop that a Gaussian path of half the radius needs; with a lookahead:
        0.9).
    reference : int
        ``lock`` only: the frame (from 0) the camera is held at (vid.stab's
        ``tripod``).
    max_shift, max_angle : float
        The largest correction applied: a shift of ``max_shift`` times the
        frame diagonal (a fraction, or pixels when > 1) and a rotation of
        ``max_angle`` degrees; larger ones mean the path estimate went wrong
        and are scaled back.
    """

    method: str = "gaussian"
    radius: int = 30
    lookahead: int | None = None
    crop_ratio: float = 0.0
    max_shift: float = 0.25
    max_angle: float = 15.0
    reference: int = 0

    def __post_init__(self):
        _check(0 <= self.radius <= 10_000, f"smoothing radius must be 0..10000 frames, got {self.radius}")
        _check(self.lookahead is None or 0 <= self.lookahead <= 10_000,
               f"lookahead must be 0..10000 frames, got {self.lookahead}")
        _check(isinstance(self.crop_ratio, (int, float)) and not isinstance(self.crop_ratio, bool)
               and (self.crop_ratio == 0 or 0.3 <= self.crop_ratio <= 1.0),
               f"crop ratio must be 0 (automatic) or in [0.3, 1], got {self.crop_ratio!r}")
        _check(isinstance(self.max_shift, (int, float)) and 0 < self.max_shift <= 100_000,
               f"max shift must be in (0, 100000] (fraction of the diagonal, or pixels when > 1), got {self.max_shift!r}")
        _check(isinstance(self.reference, int) and not isinstance(self.reference, bool) and self.reference >= 0,
               f"reference frame must be an integer >= 0, got {self.reference!r}")
        _check(isinstance(self.max_angle, (int, float)) and 0 < self.max_angle <= 90,
               f"max angle must be in (0, 90] degrees, got {self.max_angle!r}")


@dataclass(frozen=True)
class RenderConfig:
    """Compensation and output encoding.

    border : str
        A border policy registered in :data:`steadyframe.render.BORDERS`:
        ``fit`` (the default: no border ever, the zoom and the path chosen
        together), ``adaptive`` (no border, a smooth zoom that follows what
        the smoothed path needs), ``crop`` (one zoom for the whole clip),
        ``fill``, ``black``, ``replicate``, ``reflect`` ...
    max_zoom : float
        Upper bound of the crop zoom (1.0 = none): of the output's
        magnification, the smoothed path's own scale included (``fit``,
        ``adaptive``, ``crop``).
    zoom_cost : float
        ``fit`` border: what each percent of wider view is worth, as a share
        of the shake left in the output, 0 to 1 (0: the least zoom that adds
        no shake; larger: less zoom, the path bent into the frame instead;
        0.1 by default).  Above 1 the price outruns the shake and the path
        gives up whole jolts, so it is refused; ``max_zoom`` caps the zoom.
    extra_zoom : float
        A further zoom in percent on top of the border policy's (negative
        zooms out), as vid.stab's ``zoom``.
    interpolation : {"nearest", "linear", "cubic"}
        Resampling of the warp: ``cubic`` (bicubic luma, bilinear chroma on
        I420 video) keeps the picture sharper, ``linear`` is faster.
    codec : {"h264", "ffv1", "mjpeg", "hevc"}
    """

    border: str = "fit"
    max_zoom: float = 1.5
    zoom_cost: float = 0.1
    extra_zoom: float = 0.0
    interpolation: str = "cubic"
    codec: str = "h264"
    crf: int = 20
    preset: str = "veryfast"
    keep_audio: bool = True

    def __post_init__(self):
        from .render import BORDERS  # the registry knows the policies

        BORDERS.get(self.border)
        _check(1.0 <= self.max_zoom <= 4.0, f"max zoom must be in [1, 4], got {self.max_zoom}")
        _check(isinstance(self.zoom_cost, (int, float)) and not isinstance(self.zoom_cost, bool)
               and 0 <= self.zoom_cost <= 1, f"zoom cost must be in [0, 1], got {self.zoom_cost!r}")
        _check(isinstance(self.extra_zoom, (int, float)) and -50 <= self.extra_zoom <= 300,
               f"extra zoom must be in [-50, 300] percent, got {self.extra_zoom!r}")
        _one_of(self.interpolation, {"nearest", "linear", "cubic"}, "interpolation")
        _one_of(self.codec, {"h264", "ffv1", "mjpeg", "hevc"}, "codec")
        _check(0 <= self.crf <= 51, f"crf must be 0..51, got {self.crf}")


@dataclass(frozen=True)
class Config:
    """Everything one run needs."""

    analysis: AnalysisConfig = field(default_factory=AnalysisConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    smooth: SmoothConfig = field(default_factory=SmoothConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    preset: str = "default"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Config":
        parts = {}
        for f in fields(cls):
            if f.name == "preset":
                continue
            sub = dict(d.get(f.name, {}))
            if "grid" in sub:
                sub["grid"] = tuple(sub["grid"])
            parts[f.name] = f.default_factory()  # type: ignore[misc]
            parts[f.name] = replace(parts[f.name], **sub)
        return cls(**parts, preset=d.get("preset", "default"))


# --- presets named after users ------------------------------------------------
# Smoothing strengths come from benchmarks/smoothing.py: a Gaussian of radius 30
# leaves the least jitter on vibration and impacts (tracks, motors, falling
# rock); slow handheld drift (0.5-4 Hz) needs radius 60.

PRESETS: dict[str, Config] = {
    "default": Config(),
    # Low light underground: CLAHE before detection, more lenient for sparse features.
    "mine": Config(
        analysis=AnalysisConfig(clahe=True, denoise="bilateral"),
        channel=ChannelConfig(name="klt", quality=0.003, min_distance=6, klt_min_tracks=80),
        fit=FitConfig(model="similarity", min_inliers=8, threshold=3.0),
        smooth=SmoothConfig(method="gaussian", radius=30),
        render=RenderConfig(border="replicate"),
        preset="mine",
    ),
    # Drones: similarity model with moving-object rejection, strong smoothing, crop.
    "uav": Config(
        channel=ChannelConfig(name="klt"),
        fit=FitConfig(model="similarity", reject_moving=2.0),
        smooth=SmoothConfig(method="gaussian", radius=30),
        render=RenderConfig(border="crop"),
        preset="uav",
    ),
    # Handheld phones: rotation matters, the fitted zoom keeps borders out.
    "handheld": Config(
        channel=ChannelConfig(name="klt"),
        fit=FitConfig(model="similarity"),
        smooth=SmoothConfig(method="gaussian", radius=60),
        render=RenderConfig(border="fit"),
        preset="handheld",
    ),
    # Live operator view: small analysis frame, causal smoothing with short lookahead.
    "realtime": Config(
        analysis=AnalysisConfig(target_width=320),
        channel=ChannelConfig(name="klt", max_keypoints=400, klt_min_tracks=100),
        fit=FitConfig(model="similarity", iterations=200),
        smooth=SmoothConfig(method="kalman", radius=10, lookahead=0),
        render=RenderConfig(border="replicate", interpolation="linear", preset="ultrafast"),
        preset="realtime",
    ),
}

# --- flat options ---------------------------------------------------------------
# One table names every flat setting: where it lives in Config, what it means,
# which registry its choices come from.  build_config, the command line (flags,
# help and the defaults it shows) and LiveStabilizer.reconfigure all read it.


@dataclass(frozen=True)
class Option:
    """One flat setting.

    ``choices`` names the registry its values come from (``channel``,
    ``smoother``, ``estimator``, ``border``, ``model``) or lists them; ``flag``
    is its command-line spelling (default ``--name-with-dashes``; empty: not
    on the command line); ``group`` the help section it appears in.
    """

    section: str
    field: str
    help: str
    choices: str | tuple[str, ...] | None = None
    metavar: str | None = None
    flag: str | None = None
    group: str = "pipeline"
    shown_default: str | None = None


_LEARNED = "learned channels (superpoint, aliked)"
_KEYPOINTS = "keypoint refinements (descriptor channels)"

OPTIONS: dict[str, Option] = {
    "channel": Option("channel", "name", "feature channel", "channel"),
    "model": Option("fit", "model", "motion model", "model"),
    "estimator": Option("fit", "estimator", "robust estimator", "estimator"),
    "smoother": Option("smooth", "method", "path smoother", "smoother"),
    "radius": Option("smooth", "radius", "smoothing strength in frames", metavar="FRAMES",
                     flag="--strength/--radius"),
    "strength": Option("smooth", "radius", "smoothing strength in frames", flag=""),
    "lookahead": Option("smooth", "lookahead", "follow the path with this many future frames, in one pass",
                        metavar="FRAMES", shown_default="the whole clip"),
    "crop_ratio": Option("smooth", "crop_ratio", "l1 path: keep this fraction of each side of the frame",
                         shown_default="automatic, the least crop the path needs"),
    "reference": Option("smooth", "reference", "lock smoother: the frame (from 0) the camera is held at",
                        metavar="FRAME"),
    "max_shift": Option("smooth", "max_shift", "largest correction shift, fraction of the frame diagonal "
                        "(pixels when > 1)"),
    "max_angle": Option("smooth", "max_angle", "largest correction rotation", metavar="DEG"),
    "border": Option("render", "border", "border policy", "border"),
    "extra_zoom": Option("render", "extra_zoom", "further zoom on top of the border policy's", metavar="PERCENT"),
    "interpolation": Option("render", "interpolation", "interpolation of the warp (cubic: sharper, linear: faster)",
                            ("nearest", "linear", "cubic")),
    "max_zoom": Option("render", "max_zoom", "largest zoom a border policy may apply"),
    "zoom_cost": Option("render", "zoom_cost", "fit border: what each percent of wider view is worth, as a share of the "
                        "shake left, 0 to 1 (0: the least zoom that adds no shake; larger: less zoom)"),
    "scale": Option("analysis", "scale", "analysis scale in (0, 1]; 0 = from --analysis-width"),
    "analysis_width": Option("analysis", "target_width", "longer side of the analysis frame", metavar="PX"),
    "denoise": Option("analysis", "denoise", "denoising of the analysis frame",
                      ("none", "gaussian", "median", "bilateral")),
    "clahe": Option("analysis", "clahe", "contrast-limited histogram equalization before detection (low light)"),
    "low_light": Option("analysis", "low_light", "low-light handling; auto follows the measured light level",
                        ("auto", "on", "off")),
    "max_keypoints": Option("channel", "max_keypoints", "keypoints kept per frame", metavar="N"),
    "spread": Option("channel", "spread", "how keypoints are spread over the frame", ("grid", "anms", "none")),
    "matcher": Option("channel", "matcher", "descriptor matcher", ("bf", "flann")),
    "ratio": Option("channel", "ratio", "Lowe ratio for descriptor matching (0 = off)"),
    "mutual": Option("channel", "mutual", "keep only mutual nearest-neighbour matches"),
    "top_n": Option("channel", "top_n", "keep the N best matches (0 = all)", metavar="N"),
    "keypoint_border": Option("channel", "border", "drop keypoints closer than PX to the frame edge",
                              metavar="PX", group=_KEYPOINTS),
    "top_k": Option("channel", "top_k", "keep the K strongest keypoints before spreading (0 = off)",
                    metavar="K", group=_KEYPOINTS),
    "nms": Option("channel", "nms", "non-maximum suppression of detector candidates",
                  ("none", "fixed", "adaptive"), group=_KEYPOINTS),
    "nms_radius": Option("channel", "nms_radius", "base NMS radius", metavar="PX", group=_KEYPOINTS),
    "nms_threshold": Option("channel", "nms_threshold", "adaptive NMS score threshold, fraction of the median",
                            group=_KEYPOINTS),
    "weights": Option("channel", "weights", "superpoint weights file (empty: the shipped ones); "
                      "aliked: the model name (aliked-n16, aliked-t16)", metavar="FILE", group=_LEARNED),
    "hybrid_interval": Option("channel", "hybrid_interval", "superpoint: run the network every N frames, "
                              "track with KLT in between (0 = every frame)", metavar="N", group=_LEARNED),
    "deep_width": Option("channel", "deep_width", "network input width (0 = superpoint 256, aliked the analysis width)",
                         metavar="PX", group=_LEARNED),
    "deep_threshold": Option("channel", "deep_threshold", "superpoint detection threshold (0 = from the weights)",
                             group=_LEARNED),
    "deep_runtime": Option("channel", "deep_runtime", "superpoint: onnxruntime or PyTorch", ("onnx", "torch"),
                           group=_LEARNED),
    "threshold": Option("fit", "threshold", "inlier threshold", metavar="PX"),
    "min_inliers": Option("fit", "min_inliers", "fewer inliers than this is a failed fit", metavar="N"),
    "reject_moving": Option("fit", "reject_moving", "drop matches departing from the background motion by more "
                            "than PX (0 = off)", metavar="PX"),
    "fallback": Option("fit", "fallback", "first fallback when features fail", ("direct", "predict", "identity")),
    "seed": Option("fit", "seed", "random seed of the robust fit", flag=""),
    "codec": Option("render", "codec", "output codec", ("h264", "ffv1", "mjpeg", "hevc"), group="outputs"),
    "crf": Option("render", "crf", "h264/hevc quality, 0-51", group="outputs"),
    "encoder_preset": Option("render", "preset", "encoder speed preset", flag=""),
    "keep_audio": Option("render", "keep_audio", "keep the audio stream", flag="--no-audio", group="outputs"),
}

_FLAT = {name: (o.section, o.field) for name, o in OPTIONS.items()}


def option_choices(name: str) -> list[str] | None:
    """The values flat option ``name`` accepts, when it has a fixed set (from its registry)."""
    ch = OPTIONS[name].choices
    if ch is None or isinstance(ch, tuple):
        return list(ch) if ch else None
    import importlib

    module, attr = {"channel": ("features", "CHANNELS"), "smoother": ("smoothing", "SMOOTHERS"),
                    "estimator": ("motion", "ESTIMATORS"), "model": ("motion", "MODELS"),
                    "border": ("render", "BORDERS")}[ch]
    return getattr(importlib.import_module(f"steadyframe.{module}"), attr).names()


def option_default(name: str, preset: str = "default"):
    """The value flat option ``name`` has in ``preset``."""
    o = OPTIONS[name]
    return getattr(getattr(PRESETS[preset], o.section), o.field)


def flat_options() -> list[str]:
    """Names accepted by :func:`build_config` (and :func:`steadyframe.stabilize`)."""
    return sorted(_FLAT)


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _kinds(section_cls, name: str) -> set[str]:
    """The plain kinds (``bool``, ``int``, ``float``, ``None``, ...) a settings field is annotated with."""
    ann = {f.name: f.type for f in fields(section_cls)}[name]
    text = ann if isinstance(ann, str) else getattr(ann, "__name__", str(ann))
    return {t.strip() for t in text.split("|")}


def _coerce(key: str, value: Any, kinds: set[str]) -> Any:
    """``value`` as the kind of value option ``key`` holds (its field's ``kinds``); OptionError if it is not one.

    Text is read as a number or a yes/no where the option holds one, so values
    from files and environment variables work as typed ones do.
    """
    if value is None or not kinds & {"bool", "int", "float"} or (isinstance(value, str) and "str" in kinds):
        return value
    if "bool" in kinds:
        if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        if isinstance(value, (bool, int)) and value in (0, 1):
            return bool(value)
        raise OptionError(f"option {key!r} must be true or false, got {value!r}")
    what = "a number" if "float" in kinds else "a whole number"
    number = value
    if isinstance(value, str):
        try:
            number = float(value.strip())
        except ValueError:
            raise OptionError(f"option {key!r} must be {what}, got {value!r}") from None
    if isinstance(number, bool) or not isinstance(number, (int, float)):
        raise OptionError(f"option {key!r} must be {what}, got {value!r}")
    if "float" in kinds:
        return float(number) if isinstance(value, str) else number
    if not math.isfinite(number) or number != int(number):
        raise OptionError(f"option {key!r} must be {what}, got {value!r}")
    return int(number)


def with_options(cfg: Config, **options: Any) -> Config:
    """``cfg`` with flat ``options`` (see :func:`flat_options`) applied; None values are ignored.

    Unknown option names and bad values raise :class:`~steadyframe.types.OptionError`.
    """
    changes: dict[str, dict[str, Any]] = {}
    for key, value in options.items():
        if value is None:
            continue
        if key not in _FLAT:
            raise OptionError(f"unknown option {key!r}; known options: {', '.join(flat_options())}")
        section, name = _FLAT[key]
        changes.setdefault(section, {})[name] = _coerce(key, value, _kinds(type(getattr(cfg, section)), name))
    try:
        parts = {s: replace(getattr(cfg, s), **c) for s, c in changes.items()}
    except TypeError as exc:  # wrong type for a field
        raise OptionError(str(exc)) from None
    return replace(cfg, **parts)


def build_config(preset: str = "default", **options: Any) -> Config:
    """A :class:`Config` from a named preset with flat options applied on top.

    Options whose value is None are ignored, so command-line defaults of None
    leave the preset's value.  Unknown option names and values raise
    :class:`~steadyframe.types.OptionError`.
    """
    if preset not in PRESETS:
        raise OptionError(f"unknown preset {preset!r}; choose one of: {', '.join(PRESETS)}")
    return with_options(PRESETS[preset], **options)
