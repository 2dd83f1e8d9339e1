r"""``evaluate``: how steady is a video, and how much steadier than its original?

:func:`evaluate` reads a video (and optionally the original it was stabilized
from, and a jitter-free *ideal* clip) frame by frame and returns one
JSON-ready dict (``steadyframe evaluate --json`` prints it). Every metric comes
from :mod:`steadyframe.metrics` (definitions there and in ``docs/metrics.md``);
this module only streams the frames through them and states what it did.

Memory is bounded by a window of frames: the main pass holds the current and
previous frame of each stream, their masks and per-frame *scalars*; the
bundled-paths scores and the residual jitter re-read the files in their own
streamed passes. It grows with the frame size, not with the clip's length.

Every image measure of frame i is taken over the *measuring region*: the pixels
that are picture (not border fill, :class:`steadyframe.metrics.BorderTracker`)
in every stream at frame i, eroded by 3 px (:func:`steadyframe.metrics.content_region`).

Result keys (``None`` wherever a value is undefined -- never NaN or inf)
=========================================================================
``format`` = ``"steadyframe-evaluate"``, ``version`` = 1.

``inputs``
    ``video`` / ``reference`` / ``ideal``: ``{"path", "width", "height",
    "fps", "frames_declared"}`` (``reference`` / ``ideal`` None when not given).
``frames``
    Frames evaluated (N) in each of video and reference.
``settings``
    ``max_frames``, ``trim``, ``segment_frames`` (30), ``psnr_cap_db``
    (100), ``interframe_mask``, ``comparison_mask``, ``motion_estimator``,
    ``registration_criterion``, ``texture_threshold``.
``video``, ``reference`` (None without a reference): the clip summary
    * ``interframe``: ``pairs`` (N-1), ``mse_mean``, ``mse_std``,
      ``psnr_mean_db``, ``psnr_std_db``, ``ssim_mean``, ``ssim_std`` -- MSE,
      PSNR and SSIM of consecutive frames over both frames' measuring regions;
    * ``itf_db`` -- ITF = mean inter-frame PSNR (each capped at 100 dB) over
      the same regions; ``itf_whole_frame_db`` -- the same over whole frames,
      border included;
    * ``edge_density_mean`` (Canny 100/200), ``sharpness_mean`` (Laplacian
      variance), both over the measuring region; ``black_border_mean``,
      ``black_border_max`` (border-fill fractions of the frame);
    * ``output_motion``: ``roughness_px`` (RMS second difference of the
      frame-centre track measured on the frames, px/frame^2), ``hf_jitter_px``
      (its high-frequency part, px), ``failed_pairs``
      (:class:`steadyframe.metrics.OutputMotion`);
    * ``motion``: ``mean_displacement_px`` (mean inter-frame displacement of a
      3x3 lattice of frame points under the estimated motion),
      ``intensity`` (``low`` < 1 px <= ``medium`` < 3 px <= ``high``),
      ``segments`` (the class of each block of 30 frame pairs, None where a
      block has no estimated motion), ``segment_frames`` (30),
      ``estimated_pairs``, ``fallback_pairs`` and ``status_counts`` (the
      :class:`~steadyframe.types.FitStatus` of each pair);
    * ``registration`` ("A Real-time Scheme of Video Stabilization for Mobile
      Surveillance Robot"; consecutive frames registered with the estimated
      motion): ``mean_rmscd``, ``variability`` (population std),
      ``reliability`` (correct / attempted, already-registered pairs correct),
      ``attempted``, ``succeeded``, ``correct``, ``already_registered``,
      ``criterion``;
    * ``textured`` (bool): False when the clip has no texture (mean
      Laplacian variance < 2 and mean edge density < 0.001; flagged).
``comparison`` (None without a reference)
    Video frame i against reference frame i, over the measuring region:
    ``frames``, ``mse_mean``, ``psnr_mean_db``, ``ssim_mean``.
``bundled`` (None without a reference or with ``bundled=False``)
    ``cropping``, ``cropping_area``, ``distortion`` (min), ``distortion_mean``,
    ``stability_translation``, ``stability_rotation``, ``stability_mean``,
    ``stability_min`` (reference = original, video = stabilized), and
    ``sampling``: which frames fed them (``description``,
    ``crop_distortion_frames``, ``stability_window`` ``[start, stop)``,
    ``max_side``).
``residual_jitter`` (None without an ideal clip)
    ``video_px`` (RMS high-frequency misalignment of the video against the
    ideal clip), ``reference_px`` (the same for the reference), ``removed_pct``,
    and ``video`` / ``reference``: ``{"rms_px", "n_frames", "n_failed", ...}``.
``per_frame``
    ``video`` / ``reference``: ``interframe_mse``, ``interframe_psnr_db``,
    ``interframe_ssim``, ``displacement_px``, ``motion_status``, ``rmscd``,
    ``rmscd_unregistered``, ``registration_correct`` (N-1 entries, entry i for
    frames (i, i+1)); ``edge_density``, ``sharpness``, ``black_border`` and
    ``trajectory`` (``x_px``, ``y_px``, ``angle_deg``: the estimated camera
    path, frame 0 -> frame i, about the frame centre) (N entries).
    ``comparison``: ``mse``, ``psnr_db``, ``ssim`` (N). ``residual_jitter``:
    ``video`` / ``reference`` per-frame high-frequency misalignment, px (N).
``flags``
    One-line strings: anything undefined, estimated with fallbacks, trimmed,
    or texture-free.
``seconds``
    Wall time of the evaluation.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from typing import Any, Callable, Iterator

import numpy as np

from .types import FitStatus, InputError, OptionError

__all__ = ["evaluate", "EVAL_FORMAT", "SEGMENT_FRAMES", "BUNDLED_WINDOW", "BUNDLED_SAMPLES",
           "BUNDLED_MAX_SIDE", "MIN_OVERLAP", "REGISTRATION_CRITERION"]

EVAL_FORMAT = "steadyframe-evaluate"
#: Frame pairs per motion-intensity segment (about one second at 30 fps).
SEGMENT_FRAMES = 30
#: Clips up to this many frames get the bundled-paths scores from every frame;
#: longer clips: stability from the central window of this many frames.
BUNDLED_WINDOW = 120
#: Longer clips: cropping and distortion from this many evenly spaced frames.
BUNDLED_SAMPLES = 60
#: SIFT for the bundled-paths scores runs on frames whose longer side is at most this.
BUNDLED_MAX_SIDE = 640
#: Fewest pixels, as a fraction of the frame, that a registration must overlap.
MIN_OVERLAP = 0.1
#: Consecutive frames whose content moved less than this (phase correlation, px)
#: were already registered ...
ALREADY_PX = 0.25
#: ... and an attempt on them whose motion moves the frame by at most this (mean
#: lattice displacement, px) left them as they were: correct, whether the motion
#: came from a fit or a fallback.  A motion moving them farther is judged by RMSCD.
LEFT_ALONE_PX = 0.5
#: Texture-free: mean Laplacian variance below this and mean edge density below 0.001.
TEXTURE_SHARPNESS = 2.0
TEXTURE_EDGES = 1e-3

MOTION_ESTIMATOR = ("steadyframe.analysis.MotionAnalyzer with the default config (KLT tracks, "
                    "similarity model, RANSAC; fallbacks: direct alignment, prediction, identity); "
                    "displacement = mean |M p - p| over a 3x3 lattice of frame points; pairs whose "
                    "motion was predicted or assumed (identity) count as not estimated")
REGISTRATION_CRITERION = (
    "frame i+1 is registered onto frame i by warping it with the estimated motion; every pair is "
    "an attempt; it succeeded when the motion came from a real fit (status ok or direct, not "
    "predicted or identity) and the picture of frame i and the warped picture of frame i+1 "
    f"(border fill excluded, eroded by 2 px) overlap on at least {MIN_OVERLAP:.0%} of the frame; "
    "it is correct when the frames were already registered (their content moved less than "
    f"{ALREADY_PX:g} px by phase correlation) and the motion, fitted or fallen back on, left them "
    f"so (it moves the frame by at most {LEFT_ALONE_PX:g} px): leaving aligned frames as they are "
    "is the right registration; otherwise when it succeeded and RMSCD(frame i, warped frame i+1) over that overlap <= RMSCD(frame i, "
    "unwarped frame i+1) over the picture of both frames (registering did not make the alignment "
    "worse than doing nothing)")

Progress = Callable[[str, int, "int | None"], None]


def _no_progress(stage: str, done: int, total) -> None:
    pass


# --------------------------------------------------------------------------- JSON helpers

def _num(v) -> float | None:
    """A finite float rounded to 7 significant digits, or None."""
    if v is None:
        return None
    v = float(v)
    if not math.isfinite(v):
        return None
    return float(f"{v:.7g}")


def _nums(a) -> list:
    return [_num(v) for v in np.asarray(a, np.float64).ravel()]


def _clean(obj):
    """Recursively make ``obj`` JSON-ready: numpy -> Python, non-finite -> None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    if isinstance(obj, FitStatus):
        return obj.value
    return obj


def _stat(a, fn) -> float | None:
    a = np.asarray(a, np.float64)
    a = a[np.isfinite(a)]
    return _num(fn(a)) if a.size else None


# --------------------------------------------------------------------------- reading

def _probe(path, what: str) -> dict:
    from .io import probe

    if path is None:
        return None
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(f"{what} not found: {p}")
    info = probe(p)
    return {"path": p, "width": int(info.width), "height": int(info.height),
            "fps": _num(info.fps), "frames_declared": info.frame_count}


def _frames(path, limit: int | None) -> Iterator[np.ndarray]:
    from .io import open_source

    with open_source(path) as src:
        for i, f in enumerate(src):
            if limit is not None and i >= limit:
                break
            yield f.image


def _lockstep(streams: dict, trim: bool, flags: list) -> Iterator[dict]:
    """Yield ``{name: frame}`` while every stream has a frame; length policy applied."""
    its = {k: iter(v) for k, v in streams.items()}
    n = 0
    while True:
        got = {k: next(it, None) for k, it in its.items()}
        ended = [k for k, f in got.items() if f is None]
        if ended:
            alive = [k for k in got if k not in ended]
            if alive:
                if not trim:
                    raise InputError(
                        f"{' and '.join(alive)} has more frames than {' and '.join(ended)} "
                        f"({n}): lengths differ; pass --trim (trim=True) to compare the first {n}")
                flags.append(f"lengths differ: {', '.join(ended)} ended after {n} frames; "
                             f"the first {n} frames of each were compared (trim)")
            return
        yield got
        n += 1


# --------------------------------------------------------------------------- one clip

class _Clip:
    """Per-frame accumulator of one stream (video or reference).

    Holds the previous frame, its validity and measuring region, and scalars
    per frame: memory does not grow with the frame count beyond a few numbers
    per frame.
    """

    def __init__(self, name: str, width: int, height: int):
        from .analysis import MotionAnalyzer
        from .config import build_config
        from .metrics import BorderTracker, OutputMotion

        self.name = name
        self.size = (width, height)
        self.analyzer = MotionAnalyzer(build_config(), width, height)
        self.borders = BorderTracker()
        self.motion_meter = OutputMotion()
        self.prev = self.prev_valid = self.prev_region = None
        self.n = 0
        self.mse, self.psnr, self.ssim, self.psnr_whole = [], [], [], []
        self.edges, self.sharp, self.border = [], [], []
        self.motions, self.status, self.disp = [], [], []
        self.rmscd, self.unreg, self.reg_ok, self.already = [], [], [], []
        self.valid = None

    def find_border(self, img: np.ndarray) -> np.ndarray:
        """Validity (True = picture) of the next frame; kept for :meth:`push`."""
        self.valid = self.borders.push(img)
        return self.valid

    def push(self, img: np.ndarray, region: np.ndarray) -> None:
        """Measure the next frame over ``region`` (picture of every stream, eroded)."""
        from . import metrics as M
        from .metrics._common import luma_u8

        valid = self.valid
        self.border.append(1.0 - float(valid.mean()))
        gray = luma_u8(img)
        failed_before = self.motion_meter.failed
        shift = self.motion_meter.push(gray, valid)
        if self.motion_meter.failed > failed_before:
            shift = None
        if not region.any():  # nothing but border: nothing to measure texture on
            self.edges.append(0.0)
            self.sharp.append(0.0)
        else:
            self.edges.append(M.edge_density(gray, mask=region))
            self.sharp.append(M.sharpness(gray, mask=region))
        rep = self.analyzer.analyze(img, self.n)
        if self.prev is not None:
            prev = self.prev
            both = self.prev_region & region
            e = M.mse(prev, img, mask=both) if both.any() else math.nan
            self.mse.append(e)
            self.psnr.append(_capped_psnr(e))
            try:
                self.ssim.append(M.ssim(prev, img, mask=both) if both.any() else math.nan)
            except InputError:  # region too thin for a whole SSIM window
                self.ssim.append(math.nan)
            self.psnr_whole.append(_capped_psnr(M.mse(prev, img)))
            motion = np.asarray(rep.motion, np.float64)
            self.motions.append(motion)
            self.status.append(rep.status)
            estimated = rep.status in (FitStatus.OK, FitStatus.DIRECT) and np.all(np.isfinite(motion))
            self.disp.append(float(M.motion_displacements(motion[None], img.shape)[0])
                             if estimated else math.nan)
            r, u = _register(prev, img, motion if estimated else np.eye(3),
                             self.prev_valid, valid)
            self.unreg.append(u)
            self.rmscd.append(r if estimated else math.nan)
            self.reg_ok.append(estimated and math.isfinite(r))
            # frames aligned before any warp (a steady camera), left (nearly) as they
            # are by the motion the stabilizer would apply: a correct registration,
            # whether that motion came from a fit or from a fallback
            moved = float(M.motion_displacements(motion[None], img.shape)[0]) \
                if np.all(np.isfinite(motion)) else math.inf
            self.already.append(shift is not None and math.hypot(*shift) <= ALREADY_PX
                                and moved <= LEFT_ALONE_PX and math.isfinite(u))
        self.prev, self.prev_valid, self.prev_region = img, valid, region
        self.n += 1

    # ------------------------------------------------------------ results
    def summary(self, flags: list, segment: int) -> tuple[dict, dict]:
        from . import metrics as M
        from .trajectory import accumulate, to_params

        label = self.name
        pairs = len(self.mse)
        motion_summary = self.motion_meter.summary()
        sharp_mean = float(np.mean(self.sharp))
        edge_mean = float(np.mean(self.edges))
        textured = not (sharp_mean < TEXTURE_SHARPNESS and edge_mean < TEXTURE_EDGES)
        if not textured:
            flags.append(f"{label}: no texture (mean Laplacian variance {sharp_mean:.3g}, mean edge "
                         f"density {edge_mean:.3g}): motion, registration and bundled-paths "
                         "scores are undefined or meaningless")
        counts = Counter(s.value for s in self.status)
        disp = np.asarray(self.disp, np.float64)
        est = int(np.isfinite(disp).sum())
        intensity = None
        if est:
            mean_disp = float(np.nanmean(disp))
            intensity = M.motion_intensity(disp)
        else:
            mean_disp = None
            flags.append(f"{label}: no inter-frame motion could be estimated (0 of {pairs} pairs): "
                         "motion intensity undefined")
        if 0 < est < pairs:
            flags.append(f"{label}: motion not estimated on {pairs - est} of {pairs} frame pairs "
                         f"({', '.join(f'{k} {v}' for k, v in sorted(counts.items()) if k in ('predicted', 'identity'))}); "
                         "left out of displacement, intensity and registration")
        segments = []
        for k in range(0, pairs, segment):
            block = disp[k:k + segment]
            segments.append(M.motion_intensity(block) if np.isfinite(block).any() else None)
        if any(s is None for s in segments) and est:
            flags.append(f"{label}: {sum(s is None for s in segments)} motion-intensity segment(s) "
                         "have no estimated motion (null)")

        reg = M.registration_stats(np.asarray(self.rmscd, np.float64),
                                   succeeded=np.asarray(self.reg_ok, bool),
                                   unregistered=np.asarray(self.unreg, np.float64),
                                   already_registered=np.asarray(self.already, bool))
        flags.extend(f"{label}: registration: {f}" for f in reg["flags"])

        C = accumulate(np.stack(self.motions)) if self.motions else np.eye(3)[None]
        P = to_params(C, self.size)
        summary = {
            "interframe": {
                "pairs": pairs,
                "mse_mean": _stat(self.mse, np.mean), "mse_std": _stat(self.mse, np.std),
                "psnr_mean_db": _stat(self.psnr, np.mean), "psnr_std_db": _stat(self.psnr, np.std),
                "ssim_mean": _stat(self.ssim, np.mean), "ssim_std": _stat(self.ssim, np.std),
            },
            "itf_db": _stat(self.psnr, np.mean),
            "itf_whole_frame_db": _stat(self.psnr_whole, np.mean),
            "edge_density_mean": _num(edge_mean),
            "sharpness_mean": _num(sharp_mean),
            "black_border_mean": _num(np.mean(self.border)),
            "black_border_max": _num(np.max(self.border)),
            "motion": {
                "mean_displacement_px": _num(mean_disp),
                "intensity": intensity,
                "segments": segments,
                "segment_frames": segment,
                "estimated_pairs": est,
                "fallback_pairs": pairs - est,
                "status_counts": dict(sorted(counts.items())),
            },
            "registration": {k: reg[k] for k in ("mean_rmscd", "variability", "reliability",
                                                 "attempted", "succeeded", "correct",
                                                 "already_registered", "criterion")},
            "output_motion": {k: motion_summary[k] for k in ("roughness_px", "hf_jitter_px",
                                                            "failed_pairs")},
            "textured": textured,
        }
        per_frame = {
            "interframe_mse": _nums(self.mse),
            "interframe_psnr_db": _nums(self.psnr),
            "interframe_ssim": _nums(self.ssim),
            "displacement_px": _nums(disp),
            "motion_status": [s.value for s in self.status],
            "rmscd": _nums(reg["rmscd"]),
            "rmscd_unregistered": _nums(self.unreg),
            "registration_correct": [bool(v) for v in reg["correct_mask"]],
            "edge_density": _nums(self.edges),
            "sharpness": _nums(self.sharp),
            "black_border": _nums(self.border),
            "trajectory": {"x_px": _nums(P[:, 0]), "y_px": _nums(P[:, 1]),
                           "angle_deg": _nums(np.degrees(P[:, 2]))},
        }
        return summary, per_frame


def _capped_psnr(e: float) -> float:
    from .metrics import PSNR_CAP

    if e <= 0:
        return PSNR_CAP
    return min(10.0 * math.log10(255.0 * 255.0 / e), PSNR_CAP)


def _register(prev, img, motion, prev_valid, valid) -> tuple[float, float]:
    """RMSCD of ``img`` warped onto ``prev`` by ``motion``, and unwarped; NaN if no overlap.

    Each over the pixels valid in its own pair, in ``prev``'s coordinates
    (:func:`steadyframe.metrics.register_pair`), eroded by 2 px.
    """
    from .metrics import register_pair

    if not (prev_valid.any() and valid.any()):
        return math.nan, math.nan
    r = register_pair(prev, img, motion, reference_valid=prev_valid, test_valid=valid,
                      erode_px=2, min_overlap=MIN_OVERLAP)
    return r["registered"], r["unregistered"]


# --------------------------------------------------------------------------- bundled paths

def _bundled(video, reference, n: int, window: int, samples: int,
             max_side: int, flags: list, progress: Progress) -> dict:
    from .metrics import bundled_scores

    def stream(path, idx):
        want = set(idx)
        last = max(idx)
        for i, f in enumerate(_frames(path, last + 1)):
            if i in want:
                yield f

    keys = ("cropping", "cropping_area", "distortion", "distortion_mean", "stability_translation",
            "stability_rotation", "stability_mean", "stability_min")
    if n <= window:
        idx = list(range(n))
        progress("bundled", 0, 1)
        r = bundled_scores(stream(reference, idx), stream(video, idx), max_side=max_side)
        progress("bundled", 1, 1)
        out = {k: r[k] for k in keys}
        extra = r["flags"]
        sampling = {"description": f"all {n} frames", "crop_distortion_frames": [0, n],
                    "stability_window": [0, n]}
    else:
        start = (n - window) // 2
        win = list(range(start, start + window))
        step = (n - 1) / (samples - 1)
        picks = sorted({int(round(k * step)) for k in range(samples)})
        progress("bundled", 0, 2)
        rs = bundled_scores(stream(reference, win), stream(video, win), max_side=max_side)
        progress("bundled", 1, 2)
        rc = bundled_scores(stream(reference, picks), stream(video, picks), max_side=max_side)
        progress("bundled", 2, 2)
        out = {k: (rs if k.startswith("stability") else rc)[k] for k in keys}
        extra = [f for f in rs["flags"] if "stability" in f or "inter-frame" in f] + \
                [f for f in rc["flags"] if "stability" not in f and "inter-frame" not in f]
        sampling = {"description": (f"stability from the {window} consecutive frames "
                                    f"[{start}, {start + window}) of {n}; cropping and distortion "
                                    f"from {len(picks)} frames evenly spaced over all {n}"),
                    "crop_distortion_frames": picks, "stability_window": [start, start + window]}
    sampling["max_side"] = max_side
    flags.extend(f"bundled: {f}" for f in extra)
    out["sampling"] = sampling
    out["flags"] = list(extra)
    return out


# --------------------------------------------------------------------------- residual jitter

def _jitter(video, reference, ideal, n: int, trim: bool, flags: list,
            progress: Progress) -> tuple[dict, dict]:
    from .bench.jitter import residual_jitter

    out, per = {}, {}
    for name, path in (("video", video), ("reference", reference)):
        if path is None:
            out[name] = per[name] = None
            continue
        progress("jitter", 0, None)
        # residual_jitter streams both and compares the first min(...) frames
        res = residual_jitter(_frames(path, n), _frames(ideal, n))
        if res.info.get("longer") is not None or res.n_frames != n:
            if not trim:
                raise InputError(f"ideal clip {ideal} and {name} differ in length "
                                 f"({res.n_frames} frames compared of {n}); pass --trim "
                                 "(trim=True) to compare the first "
                                 f"{res.n_frames}")
            flags.append(f"residual jitter: ideal clip and {name} differ in length; the first "
                         f"{res.n_frames} frames were compared (trim)")
        d = res.to_dict(per_frame=False)
        d.pop("stabilized_size", None)
        if res.n_failed:
            flags.append(f"residual jitter: {res.n_failed} of {res.n_frames} {name} frames could not "
                         "be registered to the ideal clip (left out)")
        out[name] = d
        per[name] = _nums(res.per_frame)
    v = out["video"]["rms_px"] if out["video"] else None
    r = out["reference"]["rms_px"] if out["reference"] else None
    removed = (100.0 * (1.0 - v / r)) if (v is not None and r) else None
    return {"video_px": v, "reference_px": r, "removed_pct": _num(removed), **out}, per


# --------------------------------------------------------------------------- public

def evaluate(video: str | os.PathLike, reference: str | os.PathLike | None = None, *,
             ideal: str | os.PathLike | None = None, max_frames: int | None = None,
             trim: bool = False, segment: int = SEGMENT_FRAMES, bundled: bool = True,
             bundled_window: int = BUNDLED_WINDOW, bundled_samples: int = BUNDLED_SAMPLES,
             bundled_max_side: int = BUNDLED_MAX_SIDE,
             progress: Progress | None = None) -> dict[str, Any]:
    """Measure a video's steadiness, and compare it with its original.

    Parameters
    ----------
    video : path
        The clip to judge (typically a stabilized video); anything
        :func:`steadyframe.io.open_source` reads (file or image folder).
    reference : path, optional
        The original the video was made from. Enables the comparison,
        the reference's own curves and the bundled-paths scores.
    ideal : path, optional
        A jitter-free clip of the same scene (e.g. ``ideal.mkv`` from
        ``steadyframe synth``). Enables the residual jitter.
    max_frames : int, optional
        Evaluate only the first ``max_frames`` frames of every input.
    trim : bool
        When video, reference and ideal differ in length, compare the first
        ``min`` frames and flag it; by default different lengths are an error.
    segment : int
        Frame pairs per motion-intensity segment (default 30).
    bundled : bool
        Compute the bundled-paths scores (SIFT; the slowest part).
    bundled_window, bundled_samples, bundled_max_side
        Subsampling of the bundled-paths scores: clips of at most
        ``bundled_window`` frames use every frame; longer clips take stability
        from the central ``bundled_window`` consecutive frames and cropping /
        distortion from ``bundled_samples`` evenly spaced frames. SIFT runs on
        frames downscaled to a longer side of ``bundled_max_side`` px.
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    dict
        JSON-ready (no NaN, no inf); keys in the module docstring.

    Raises
    ------
    InputError
        Missing or unreadable file, not a video, fewer than 2 frames, frames of
        different sizes in video and reference, different lengths (without
        ``trim``).
    OptionError
        Bad ``max_frames`` / ``segment`` / subsampling settings.
    """
    t0 = time.perf_counter()
    progress = progress or _no_progress
    for name, v, lo in (("max_frames", max_frames, 2), ("segment", segment, 1),
                        ("bundled_window", bundled_window, 13), ("bundled_samples", bundled_samples, 2),
                        ("bundled_max_side", bundled_max_side, 64)):
        if v is None and name == "max_frames":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise OptionError(f"{name} must be an integer >= {lo}, got {v!r}")
    flags: list[str] = []
    vinfo = _probe(video, "video")
    rinfo = _probe(reference, "reference")
    iinfo = _probe(ideal, "ideal clip")
    w, h = vinfo["width"], vinfo["height"]
    for info, what in ((rinfo, "reference"), (iinfo, "ideal clip")):
        if info is not None and (info["width"], info["height"]) != (w, h):
            raise InputError(f"video is {w}x{h} but {what} {info['path']} is "
                             f"{info['width']}x{info['height']}: frames must be the same size")
    # lengths known up front (declared counts, within max_frames)
    if not trim:
        def eff(info):
            c = info["frames_declared"] if info else None
            return None if c is None else (c if max_frames is None else min(c, max_frames))
        nv = eff(vinfo)
        for info, what in ((rinfo, "reference"), (iinfo, "ideal clip")):
            ni = eff(info)
            if nv is not None and ni is not None and ni != nv:
                raise InputError(f"video has {nv} frames but {what} {info['path']} has {ni}: "
                                 "lengths differ; pass --trim (trim=True) to compare the first "
                                 f"{min(nv, ni)}")

    streams = {"video": _frames(video, max_frames)}
    if reference is not None:
        streams["reference"] = _frames(reference, max_frames)
    clips = {k: _Clip(k, w, h) for k in streams}
    cmp_mse, cmp_psnr, cmp_ssim = [], [], []
    cmp_empty = 0
    total = vinfo["frames_declared"]
    if max_frames is not None and total is not None:
        total = min(total, max_frames)
    from . import metrics as M

    n = 0
    for got in _lockstep(streams, trim, flags):
        for k, img in got.items():
            if img.shape[:2] != (h, w):
                raise InputError(f"{k} frame {n} is {img.shape[1]}x{img.shape[0]}, not {w}x{h}")
            clips[k].find_border(img)
        # every measure of frame n looks at the picture of every stream, eroded
        region = M.content_region(*(c.valid for c in clips.values()))
        for k, img in got.items():
            clips[k].push(img, region)
        if reference is not None:
            if region.any():
                e = M.mse(got["video"], got["reference"], mask=region)
                cmp_mse.append(e)
                cmp_psnr.append(_capped_psnr(e))
                try:
                    cmp_ssim.append(M.ssim(got["video"], got["reference"], mask=region))
                except InputError:
                    cmp_ssim.append(math.nan)
            else:
                cmp_empty += 1
                cmp_mse.append(math.nan), cmp_psnr.append(math.nan), cmp_ssim.append(math.nan)
        del got
        n += 1
        progress("evaluate", n, total)
    if n < 2:
        raise InputError(f"{vinfo['path']} has {n} frame{'s' if n != 1 else ''}: evaluate needs at "
                         "least 2")
    if cmp_empty:
        flags.append(f"comparison: {cmp_empty} of {n} frames have no content pixels in common "
                     "(all black border): left out")

    summaries, per_frame = {}, {}
    for k in ("video", "reference"):
        if k in clips:
            summaries[k], per_frame[k] = clips[k].summary(flags, segment)
        else:
            summaries[k] = per_frame[k] = None
    clips.clear()

    comparison = None
    per_frame["comparison"] = None
    if reference is not None:
        comparison = {"frames": int(np.isfinite(cmp_mse).sum()), "mse_mean": _stat(cmp_mse, np.mean),
                      "psnr_mean_db": _stat(cmp_psnr, np.mean), "ssim_mean": _stat(cmp_ssim, np.mean)}
        per_frame["comparison"] = {"mse": _nums(cmp_mse), "psnr_db": _nums(cmp_psnr),
                                   "ssim": _nums(cmp_ssim)}

    bund = None
    if reference is not None and bundled:
        bund = _bundled(vinfo["path"], rinfo["path"], n, bundled_window,
                        bundled_samples, bundled_max_side, flags, progress)

    jit = None
    per_frame["residual_jitter"] = None
    if ideal is not None:
        jit, per_frame["residual_jitter"] = _jitter(vinfo["path"], rinfo and rinfo["path"],
                                                    iinfo["path"], n, trim, flags, progress)

    result = {
        "format": EVAL_FORMAT,
        "version": 1,
        "inputs": {"video": vinfo, "reference": rinfo, "ideal": iinfo},
        "frames": n,
        "settings": {
            "max_frames": max_frames,
            "trim": bool(trim),
            "segment_frames": segment,
            "psnr_cap_db": M.PSNR_CAP,
            "interframe_mask": ("picture of every stream in both frames, eroded 3 px "
                                "(itf_whole_frame_db: whole frames)"),
            "comparison_mask": "picture of every stream, eroded 3 px",
            "border_rule": ("dark (luma <= 24), flat (5x5 std <= 3), connected to the frame edge, "
                            "outside the picture's convex hull where the hull meets picture, at "
                            "the clip's fill level"),
            "motion_estimator": MOTION_ESTIMATOR,
            "registration_criterion": REGISTRATION_CRITERION,
            "texture_threshold": {"sharpness_below": TEXTURE_SHARPNESS,
                                  "edge_density_below": TEXTURE_EDGES},
        },
        "video": summaries["video"],
        "reference": summaries["reference"],
        "comparison": comparison,
        "bundled": bund,
        "residual_jitter": jit,
        "per_frame": per_frame,
        "flags": flags,
        "seconds": round(time.perf_counter() - t0, 3),
    }
    return _clean(result)
