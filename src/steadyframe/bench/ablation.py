"""``steadyframe bench ablation``: the mine-rescue paper's Table 4 (ablation of the detector refinements).

Rows (the mine-rescue paper §2.3 / Table 4): ``baseline``, ``+ border removal``, ``+ Top-K``,
``+ adaptive NMS`` and ``full`` (all three), defined per channel in
:data:`ABLATION_ROWS` as :class:`~steadyframe.config.ChannelConfig` overrides,
so that a channel that gains the refinements (SuperPoint) only adds an entry.

For ORB the baseline is plain ORB: the detector's candidates ranked by
Harris score (``spread="none"``), no border removal (``border=0``), no Top-K,
no NMS.  ``+ border removal`` drops keypoints within b = 40 analysis pixels of
the edge (OpenCV's ORB already detects nothing within its 31 px
``edgeThreshold`` of the edge at full scale, so a smaller b would change
nothing); ``+ Top-K`` keeps the K = 500 strongest (of up to 1000);
``+ adaptive NMS`` is :func:`steadyframe.keypoints.nms_adaptive` (base radius
4 px, dynamic threshold 0.1 x median score).  Each row changes only these
fields; every other setting is the engine default (similarity model, RANSAC,
Gaussian smoothing radius 15, black border).  SuperPoint's rows are the same
with b = 8 px: the network, unlike ORB, detects up to the frame edge.

Each clip of the synthetic suite (:mod:`steadyframe.bench.synth`, exact ground
truth) is stabilized with :func:`steadyframe.api.stabilize` (lossless FFV1,
into a temporary folder) and scored:

* ``psnr_db``: ITF, the mean inter-frame PSNR of the stabilized clip (each
  PSNR capped at 100 dB), over the pixels that are content in both frames
  (``mask="auto"``: black borders excluded);
* ``ssim``: mean inter-frame SSIM, same pairs and mask;
* ``jitter_px``: residual jitter against the ideal clip
  (:func:`~steadyframe.bench.jitter.residual_jitter_files`, RMS px);
* ``mean_inliers``: mean RANSAC inliers per frame (from the run's summary).

The table reports the mean over clips per row, plus per-clip rows in JSON.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..types import OptionError

__all__ = ["ABLATION_ROWS", "ROW_NAMES", "DEFAULT_CLIPS", "SEED000_TABLE4", "run_ablation",
           "format_ablation", "clip_specs"]

ROW_NAMES = ("baseline", "+ border removal", "+ Top-K", "+ adaptive NMS", "full")

_ORB_BASE = {"spread": "none", "border": 0, "top_k": 0, "nms": "none"}
_BORDER = {"border": 40}
_TOPK = {"top_k": 500}
_ANMS = {"nms": "adaptive", "nms_radius": 4.0, "nms_threshold": 0.1}

#: channel -> ((row name, ChannelConfig overrides), ...), in Table 4's order.
ABLATION_ROWS: dict[str, tuple[tuple[str, dict], ...]] = {
    "orb": (
        ("baseline", dict(_ORB_BASE)),
        ("+ border removal", {**_ORB_BASE, **_BORDER}),
        ("+ Top-K", {**_ORB_BASE, **_TOPK}),
        ("+ adaptive NMS", {**_ORB_BASE, **_ANMS}),
        ("full", {**_ORB_BASE, **_BORDER, **_TOPK, **_ANMS}),
    ),
    # SuperPoint (the mine-rescue paper's own channel): the baseline is the network's 3x3
    # heatmap maxima ranked by score, no border removal, no Top-K, no NMS.
    # The network's keypoints reach the frame edge, so b = 8 px (one cell).
    # The network runs on every frame over the whole analysis frame, as in the paper (not the
    # channel's fast default: a keyframe every 5 frames at 256 px).
    "superpoint": tuple((name, {**opts, "hybrid_interval": 0, "deep_width": 8192}) for name, opts in (
        ("baseline", dict(_ORB_BASE)),
        ("+ border removal", {**_ORB_BASE, "border": 8}),
        ("+ Top-K", {**_ORB_BASE, **_TOPK}),
        ("+ adaptive NMS", {**_ORB_BASE, **_ANMS}),
        ("full", {**_ORB_BASE, "border": 8, **_TOPK, **_ANMS}),
    )),
}

#: the mine-rescue paper's only stated Table 4 figures (SuperPoint, real mine videos): the full configuration.
SEED000_TABLE4 = {"full": {"psnr_db": 40.06, "ssim": 0.6776}}

#: (name, SynthSpec keyword overrides) of the default suite: 640x360, 90 frames.
DEFAULT_CLIPS: tuple[tuple[str, dict], ...] = (
    ("vibration-high", dict(jitter="vibration", intensity="high")),
    ("impacts-high", dict(jitter="impacts", intensity="high")),
    ("handheld-medium-lowlight", dict(jitter="handheld", intensity="medium", low_light=True, noise=2.0)),
)


def clip_specs(clips=DEFAULT_CLIPS, *, size=(640, 360), n_frames: int = 90, photo: str = "astronaut",
               seed: int = 0):
    """``[(name, SynthSpec)]`` of the suite (slow pan path)."""
    from .synth import SynthSpec

    out = []
    for i, (name, kw) in enumerate(clips):
        spec = dict(photo=photo, size=tuple(size), n_frames=n_frames, path="pan", seed=seed + i)
        spec.update(kw)
        out.append((name, SynthSpec(**spec)))
    return out


def _score(stabilized: str, ideal: str) -> dict:
    from ..metrics import PSNR_CAP, interframe_series
    from .jitter import _read_video, residual_jitter_files

    ser = interframe_series(_read_video(stabilized), mask="auto")
    psnr = np.minimum(np.asarray(ser["psnr"], np.float64), PSNR_CAP)
    ssim = np.asarray(ser["ssim"], np.float64)
    jit = residual_jitter_files(stabilized, ideal)
    return {"psnr_db": float(np.nanmean(psnr)), "ssim": float(np.nanmean(ssim)),
            "jitter_px": None if not math.isfinite(jit.rms_px) else float(jit.rms_px),
            "jitter_failed_frames": jit.n_failed}


def run_ablation(channels: Sequence[str] = ("orb",), clips=None, *, size=(640, 360), n_frames: int = 90,
                 photo: str = "astronaut", seed: int = 0, workdir: str | os.PathLike | None = None,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Run the ablation; returns ``{"rows", "per_clip", "clips", "settings", "seed000"}``."""
    from ..api import stabilize
    from ..config import build_config
    from .synth import synthesize, write_clip

    for ch in channels:
        if ch not in ABLATION_ROWS:
            raise OptionError(f"channel {ch!r} has no ablation rows; choose one of: {', '.join(ABLATION_ROWS)}")
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or not 3 <= n_frames <= 100_000:
        raise OptionError(f"frames must be 3..100000, got {n_frames!r}")
    specs = clip_specs(DEFAULT_CLIPS if clips is None else clips, size=size, n_frames=n_frames,
                       photo=photo, seed=seed)
    t0 = time.perf_counter()
    per_clip = []
    with tempfile.TemporaryDirectory(prefix="steadyframe-ablation-", dir=workdir) as tmp:
        tmp = Path(tmp)
        clip_info = []
        for name, spec in specs:
            clip = synthesize(spec)
            paths = write_clip(clip, tmp / name, codec="ffv1")
            clip_info.append({"name": name, "spec": spec.to_dict(), "paths": paths,
                              "shake": clip.stats()["mean_centre_step_px"]})
        for ch in channels:
            base = build_config("default", channel=ch, codec="ffv1")
            for row, overrides in ABLATION_ROWS[ch]:
                cfg = replace(base, channel=replace(base.channel, name=ch, **overrides))
                for ci in clip_info:
                    if progress:
                        progress(f"{ch} {row} {ci['name']}")
                    out = tmp / ci["name"] / f"stab-{ch}-{ROW_NAMES.index(row) if row in ROW_NAMES else row}.mkv"
                    res = stabilize(str(ci["paths"]["shaky"]), str(out), config=cfg)
                    sc = _score(str(out), str(ci["paths"]["ideal"]))
                    per_clip.append({"channel": ch, "row": row, "clip": ci["name"], **sc,
                                     "mean_inliers": float(res.summary.get("mean_inliers", float("nan"))),
                                     "mean_keypoints": float(res.summary.get("mean_keypoints", float("nan"))),
                                     "fell_back": int(res.summary.get("fell_back", 0)),
                                     "overrides": overrides})
                    out.unlink(missing_ok=True)
        # the unstabilized clips, for reference
        ref = []
        for ci in clip_info:
            sc = _score(str(ci["paths"]["shaky"]), str(ci["paths"]["ideal"]))
            ref.append({"clip": ci["name"], **sc})
    rows = []
    for ch in channels:
        for row, overrides in ABLATION_ROWS[ch]:
            rr = [r for r in per_clip if r["channel"] == ch and r["row"] == row]
            agg = {"channel": ch, "row": row, "overrides": overrides, "clips": len(rr)}
            for k in ("psnr_db", "ssim", "jitter_px", "mean_inliers", "mean_keypoints"):
                v = [r[k] for r in rr if r[k] is not None and math.isfinite(r[k])]
                agg[k] = float(np.mean(v)) if v else None
            agg["fell_back"] = int(sum(r["fell_back"] for r in rr))
            rows.append(agg)
    unstab = {"row": "unstabilized"}
    for k in ("psnr_db", "ssim", "jitter_px"):
        v = [r[k] for r in ref if r[k] is not None]
        unstab[k] = float(np.mean(v)) if v else None
    return {
        "rows": rows,
        "per_clip": per_clip,
        "unstabilized": unstab,
        "unstabilized_per_clip": ref,
        "clips": [{"name": c["name"], "spec": c["spec"], "mean_shake_px": round(c["shake"], 3)}
                  for c in clip_info],
        "settings": {"channels": list(channels), "size": list(size), "n_frames": n_frames, "photo": photo,
                     "seed": seed, "seconds": round(time.perf_counter() - t0, 2),
                     "psnr": "ITF: mean inter-frame PSNR (capped at 100 dB), black border masked out",
                     "ssim": "mean inter-frame SSIM, black border masked out",
                     "jitter": "residual_jitter_files vs the ideal clip, RMS px"},
        "seed000": SEED000_TABLE4,
    }


def format_ablation(result: dict) -> str:
    """the mine-rescue paper Table 4 shaped: one line per configuration, PSNR / SSIM / jitter / inliers."""
    st = result["settings"]
    out = [f"steadyframe bench ablation (the mine-rescue paper Table 4 shape): {len(result['clips'])} synthetic clips "
           f"({', '.join(c['name'] for c in result['clips'])}), {st['size'][0]}x{st['size'][1]}, "
           f"{st['n_frames']} frames; means over clips",
           "PSNR = ITF (mean inter-frame PSNR, dB), SSIM = mean inter-frame SSIM (black border masked), "
           "jitter = residual vs ideal clip (px RMS, lower is better)", ""]
    hdr = ["channel", "configuration", "PSNR dB", "SSIM", "jitter px", "inliers", "keypoints", "fallbacks"]
    rows = []

    def f(v, nd):
        return "-" if v is None else f"{v:.{nd}f}"

    for r in result["rows"]:
        rows.append([r["channel"], r["row"], f(r["psnr_db"], 2), f(r["ssim"], 4), f(r["jitter_px"], 3),
                     f(r["mean_inliers"], 1), f(r["mean_keypoints"], 0), str(r["fell_back"])])
    u = result["unstabilized"]
    rows.append(["-", "unstabilized input", f(u["psnr_db"], 2), f(u["ssim"], 4), f(u["jitter_px"], 3), "-", "-", "-"])
    s = result["seed000"]["full"]
    rows.append(["superpoint", "full (the mine-rescue paper, real mine videos)", f(s["psnr_db"], 2), f(s["ssim"], 4), "-", "-", "-", "-"])
    widths = [max(len(x[i]) for x in rows + [hdr]) for i in range(len(hdr))]
    line = lambda r: "  ".join(v.ljust(w) if i < 2 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths)))
    out += [line(hdr), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    out.append("")
    out.append("per clip (PSNR dB / SSIM / jitter px):")
    for c in result["clips"]:
        cells = [r for r in result["per_clip"] if r["clip"] == c["name"]]
        txt = "; ".join(f"{r['row']} {f(r['psnr_db'], 2)}/{f(r['ssim'], 3)}/{f(r['jitter_px'], 3)}" for r in cells)
        out.append(f"  {c['name']}: {txt}")
    out.append(f"({st['seconds']} s)")
    return "\n".join(out)
