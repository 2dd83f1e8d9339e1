"""The one-screen summary of a run (also the ``--json`` document) and its transforms log."""

from __future__ import annotations

import numpy as np

from .engine import PathPlan
from .intensity import motion_displacements, motion_intensity
from .transforms_log import TransformsLog
from .types import FitStatus, FrameReport

__all__ = ["summarize", "make_log", "roughness", "displacements"]


def displacements(reports: list[FrameReport], size: tuple[int, int]) -> np.ndarray:
    """Mean inter-frame displacement of each frame after the first, pixels (as ``evaluate`` measures it)."""
    if len(reports) < 2:
        return np.zeros(0)
    return motion_displacements(np.stack([r.motion for r in reports[1:]]), (size[1], size[0]))


def roughness(track: np.ndarray) -> float:
    """RMS second difference of a centre track (N, 2), px/frame^2: shake, not pans."""
    if len(track) < 3:
        return 0.0
    d2 = np.diff(track, n=2, axis=0)
    return float(np.sqrt(np.mean(np.sum(d2 ** 2, axis=1))))


def _centre_track(mats: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0, 1.0])
    p = mats @ c
    return p[:, :2] / p[:, 2:3]


def summarize(reports: list[FrameReport], plan: PathPlan, size: tuple[int, int], *,
              seconds: float, channel: str) -> dict:
    """The run's figures: frames, speed, features, fallbacks, motion intensity, path, zoom."""
    n = len(reports)
    statuses = {s.value: 0 for s in FitStatus}
    for r in reports:
        statuses[r.status.value] += 1
    fitted = [r for r in reports[1:] if r.status == FitStatus.OK]
    disp = displacements(reports, size)
    raw = _centre_track(plan.trajectory, size)
    # camera motion the estimate says is left in the output: the corrected trajectory
    out = _centre_track(np.einsum("nij,njk->nik", plan.correction, plan.trajectory), size)
    centre = _centre_track(np.tile(np.eye(3), (len(raw), 1, 1)), size)
    shift = np.hypot(*(_centre_track(plan.correction, size) - centre).T)
    zoom = np.asarray(plan.zoom, dtype=np.float64)
    channels: dict[str, int] = {}
    for r in reports:
        name = getattr(r, "channel", "") or channel
        channels[name] = channels.get(name, 0) + 1
    return {
        "frames": n,
        "seconds": round(seconds, 3),
        "fps": round(n / seconds, 2) if seconds > 0 else None,
        "channel": channel,
        "channels": channels,
        "mean_keypoints": round(float(np.mean([r.n_keypoints for r in reports])), 1) if n else 0.0,
        "mean_inliers": round(float(np.mean([r.n_inliers for r in fitted])), 1) if fitted else 0.0,
        "fell_back": sum(1 for r in reports if r.fell_back),
        "status_counts": {k: v for k, v in statuses.items() if v},
        "mean_displacement_px": round(float(np.mean(disp)), 3) if len(disp) else 0.0,
        "motion_intensity": motion_intensity(disp) if len(disp) else "low",
        "roughness_in_px": round(roughness(raw), 3),
        "path_roughness_out_px": round(roughness(out), 3),
        "mean_correction_px": round(float(np.mean(shift)), 3) if len(shift) else 0.0,
        "min_zoom": round(float(np.min(zoom)), 4) if len(zoom) else 1.0,
        "mean_zoom": round(float(np.mean(zoom)), 4) if len(zoom) else 1.0,
        "max_zoom": round(float(np.max(zoom)), 4) if len(zoom) else 1.0,
        # share of the picture the zoom crops away (area), percent
        "cropped_pct_mean": round(float(np.mean(100 * (1 - 1 / zoom ** 2))), 2) if len(zoom) else 0.0,
        "cropped_pct_max": round(float(np.max(100 * (1 - 1 / zoom ** 2))), 2) if len(zoom) else 0.0,
    }


def make_log(reports: list[FrameReport], plan: PathPlan, header: dict, summary: dict) -> TransformsLog:
    """The transforms log of a run: its reports, plan and summary."""
    return TransformsLog(header=header, reports=reports, trajectory=plan.trajectory,
                         smoothed=plan.smoothed, correction=plan.correction, zoom=plan.zoom,
                         summary=summary)
