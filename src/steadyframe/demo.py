"""``steadyframe demo``: stabilize a built-in shaky clip whose answer is known.

The clip is synthesized from a real photograph shipped with scikit-image: an
intentional slow pan plus high-intensity vibration (the kind a tracked robot
gives).  Because the jitter-free clip is rendered too, the demo can say how
much jitter it removed, measured by image registration against that clip.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path


__all__ = ["run_demo", "DEMO_SPEC"]

DEMO_SPEC = dict(photo="astronaut", size=(640, 360), fps=30.0, path="pan", jitter="vibration",
                 intensity="high", seed=7)


def run_demo(folder: str | os.PathLike = "steadyframe-demo", *, frames: int = 240, progress=None,
             **options) -> dict:
    """Synthesize the demo clip into ``folder``, stabilize it, measure it; return the figures.

    Writes ``shaky.mp4``, ``ideal.mkv``, ``truth.json``, ``stabilized.mp4``,
    ``panels.mp4``, ``transforms.jsonl``, ``trajectory.png`` and
    ``summary.json``.  ``options`` go to :func:`steadyframe.stabilize`.
    """
    from .api import stabilize
    from .bench.jitter import residual_jitter_files
    from .bench.synth import SynthSpec, synthesize, write_clip

    from .io import ensure_folder

    folder = ensure_folder(folder, "demo folder")
    spec = SynthSpec(n_frames=frames, **DEMO_SPEC)
    clip = synthesize(spec)
    paths = write_clip(clip, folder, codec="h264")
    out = folder / "stabilized.mp4"
    files = {
        "shaky": str(paths["shaky"]),
        "ideal": str(paths["ideal"]),
        "truth": str(paths["truth"]),
        "stabilized": str(out),
        "panels": str(folder / "panels.mp4"),
        "transforms": str(folder / "transforms.jsonl"),
        "plot": str(folder / "trajectory.png"),
        "summary": str(folder / "summary.json"),
    }
    t0 = time.perf_counter()
    res = stabilize(paths["shaky"], out, transforms=files["transforms"], panels=files["panels"],
                    plot=files["plot"], progress=progress, **options)
    seconds = time.perf_counter() - t0
    before = residual_jitter_files(paths["shaky"], paths["ideal"])
    after = residual_jitter_files(out, paths["ideal"])
    b, a = float(before.rms_px), float(after.rms_px)
    result = {
        "photo": spec.photo,
        "width": spec.size[0],
        "height": spec.size[1],
        "frames": spec.n_frames,
        "jitter": spec.jitter,
        "intensity": spec.intensity,
        "jitter_before_px": round(b, 4),
        "jitter_after_px": round(a, 4),
        "jitter_removed_pct": round(100.0 * (1.0 - a / b), 2) if b > 0 else 0.0,
        "fps": round(spec.n_frames / seconds, 1),
        "channel": res.summary["channel"],
        "summary": res.summary,
        "folder": str(folder),
        "files": files,
    }
    Path(files["summary"]).write_text(json.dumps(result, indent=2) + "\n")
    return result
