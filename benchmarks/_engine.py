"""The few steadyframe calls below the public API that the benchmarks make, in one place.

``speed`` times the stages one by one and ``smoothing`` plans paths from exact
motions, so both need more than :func:`steadyframe.stabilize`.  They go through
these functions, which say what they promise and hide where the engine keeps
each step: the path planner is ``steadyframe.engine.plan_clip`` where that
module exists, else ``steadyframe.pipeline.plan_path`` (the same contract).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np



def plan(motions, size: tuple[int, int], cfg):
    """The path plan (``trajectory``, ``smoothed``, ``correction``, ``zoom``) that
    ``stabilize`` derives from ``motions`` ((N-1, 3, 3), frame i to i+1) with ``cfg``."""
    motions = np.asarray(motions, dtype=np.float64).reshape(-1, 3, 3)
    try:
        from steadyframe.engine import plan_clip
    except ImportError:
        from steadyframe.pipeline import plan_path

        return plan_path(motions, size, cfg)
    return plan_clip(motions, size, cfg)


def plan_residual(clip, p) -> float:
    """Residual jitter (px) of plan ``p`` on a synthetic clip: the high-frequency
    misalignment of each corrected frame against its ideal frame
    (``bench.jitter.path_jitter``, cutoff 15 frames), in output pixels."""
    from steadyframe.bench.jitter import path_jitter

    shake = np.einsum("nij,njk->nik", clip.shaky_path, np.linalg.inv(clip.ideal_path))
    return path_jitter(np.einsum("nij,njk->nik", p.correction, shake), clip.size)


def exact_residual(clip, cfg):
    """``(residual jitter px, plan)`` of ``cfg`` planning from a synthetic clip's exact motions
    (:func:`plan_residual`)."""
    p = plan(clip.motions(), clip.size, cfg)
    return plan_residual(clip, p), p


def analyze(frames: Iterable, cfg, size: tuple[int, int]) -> list:
    """One :class:`~steadyframe.types.FrameReport` per frame, as the offline run's
    first pass makes them: decoded frames are analysed from their luma plane when
    they carry one (``Frame.luma``), else from ``image``."""
    from steadyframe.analysis import MotionAnalyzer

    analyzer = MotionAnalyzer(cfg, *size)
    reports = []
    for n, fr in enumerate(frames):
        luma = getattr(fr, "luma", None)
        reports.append(analyzer.analyze(fr.image if luma is None else luma, n, fr.time))
    return reports


def warp(fr, correction: np.ndarray, border: str, *, planes: bool) -> tuple[np.ndarray, bool]:
    """Decoded frame ``fr`` warped by ``correction`` under border policy ``border``:
    ``(I420 planes, True)`` when ``planes`` and the frame carries them, else ``(BGR, False)``."""
    from steadyframe.render import BORDERS
    from steadyframe.warp import warp_frame, warp_i420

    mode = BORDERS.get(border).warp_mode  # e.g. a zoom policy warps with edge replication
    yuv = getattr(fr, "yuv", None)
    if planes and yuv is not None:
        return warp_i420(yuv, correction, mode), True
    return warp_frame(fr.image, correction, mode), False
