"""Residual jitter left by each smoother and strength, with the estimator taken out.

Feeds the *exact* inter-frame motions of synthetic clips (bench.synth) to the
path planner, so the table isolates the smoother: the residual is the
high-frequency misalignment between each corrected frame and its ideal frame
(``bench.jitter.path_jitter``, cutoff 15 frames), in pixels.  This is what the
default smoother and radius were chosen from.

    .venv/bin/python -m benchmarks smoothing            # 12 clips x 300 frames, ~1 min
    .venv/bin/python -m benchmarks smoothing --quick    # 8 clips x 90 frames
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from . import _common as C
from . import _engine

CANDIDATES = [("gaussian", 15), ("gaussian", 20), ("gaussian", 30), ("gaussian", 45), ("gaussian", 60),
              ("kalman", 10), ("kalman", 20), ("kalman-median", 20), ("average", 30), ("median", 30),
              ("l1", 30)]


def residual(clip, smoother: str, radius: int) -> float:
    """High-frequency misalignment (px) left when ``smoother`` plans the path from the exact motions
    (the path itself: ``black`` border, so that no border policy's zoom or easing enters the figure)."""
    from steadyframe.config import build_config

    return _engine.exact_residual(clip, build_config(smoother=smoother, radius=radius, border="black"))[0]


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--quick", action="store_true", help="fewer clips and frames (8 clips x 90 frames)")
    args = ap.parse_args(argv)
    from steadyframe.bench.synth import SynthSpec, synthesize

    n = 90 if args.quick else args.frames
    jitters = ["vibration", "handheld"] if args.quick else ["vibration", "impacts", "handheld"]
    clips = {}
    for jit, inten, path in itertools.product(jitters, ["medium", "high"], ["static", "pan"]):
        clips[f"{jit}/{inten}/{path}"] = synthesize(SynthSpec(n_frames=n, size=(640, 360), seed=1, jitter=jit,
                                                              intensity=inten, path=path))
    t0 = time.perf_counter()
    table = {c: [residual(clip, *c) for clip in clips.values()] for c in CANDIDATES}
    names = list(clips)
    print(f"Residual jitter (px) with exact motions, 640x360, {n} frames per clip\n")
    print("| smoother | radius | mean | median | " + " | ".join(names) + " |")
    print("|---|---|---|---|" + "---|" * len(names))
    for (sm, r), vals in table.items():
        print(f"| {sm} | {r} | {np.mean(vals):.3f} | {np.median(vals):.3f} | "
              + " | ".join(f"{v:.2f}" for v in vals) + " |")
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    print(f"\nCommand: `{C.command(__name__, argv)}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
