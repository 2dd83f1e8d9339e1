"""Residual jitter under a zoom cap: ``adaptive`` against ``fit``, with the estimator taken out.

Feeds the *exact* inter-frame motions of synthetic clips (bench.synth) to the
path planner with ``--max-zoom`` set below what the smoothed path needs, and
prints the residual jitter each border policy leaves (the high-frequency
misalignment between each corrected frame and its ideal frame,
``bench.jitter.path_jitter``, in pixels), its mean zoom, and the ratio of
``fit``'s jitter to ``adaptive``'s.  ``adaptive`` eases the path towards a
half-strength one, then towards no correction, where the cap binds; ``fit``
(at zoom cost 0: the least zoom that keeps the smoothed path) bends the path
into the frame by its quadratic program.

    .venv/bin/python -m benchmarks zoom_cap             # 12 clips x 300 frames, caps 1.05 1.1 1.2
    .venv/bin/python -m benchmarks zoom_cap --quick     # 4 clips x 120 frames
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from . import _common as C
from . import _engine


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--caps", type=float, nargs="+", default=[1.05, 1.1, 1.2], help="zoom caps (default 1.05 1.1 1.2)")
    ap.add_argument("--quick", action="store_true", help="4 clips x 120 frames")
    args = ap.parse_args(argv)
    if args.frames < 30 or any(not 1.0 <= c <= 4.0 for c in args.caps):
        ap.error("--frames must be at least 30 and every cap within [1, 4]")
    from steadyframe.bench.synth import SynthSpec, synthesize
    from steadyframe.config import build_config

    n = 120 if args.quick else args.frames
    jitters = ["vibration", "handheld"] if args.quick else ["vibration", "impacts", "handheld"]
    intensities = ["high"] if args.quick else ["medium", "high"]
    t0 = time.perf_counter()
    rows, ratios = [], {c: [] for c in args.caps}
    for jit, inten, path in itertools.product(jitters, intensities, ["static", "pan"]):
        clip = synthesize(SynthSpec(n_frames=n, size=(640, 360), seed=1, jitter=jit, intensity=inten, path=path))
        free, free_plan = _engine.exact_residual(clip, build_config(border="adaptive"))
        for cap in args.caps:
            ja, pa = _engine.exact_residual(clip, build_config(border="adaptive", max_zoom=cap))
            jf, pf = _engine.exact_residual(clip, build_config(border="fit", zoom_cost=0, max_zoom=cap))
            binds = float(free_plan.zoom.max()) > cap + 1e-6
            if binds:
                ratios[cap].append(jf / ja)
            rows.append([f"{jit}/{inten}/{path}", cap, "yes" if binds else "no", free, ja, float(pa.zoom.mean()),
                         jf, float(pf.zoom.mean()), jf / ja])
    print(f"Residual jitter (px) under a zoom cap, exact motions, 640x360, {n} frames per clip\n")
    print(C.table(["clip", "cap", "cap binds", "uncapped adaptive", "adaptive", "adaptive mean zoom", "fit",
                   "fit mean zoom", "fit / adaptive"], rows, 3))
    print("\nWhere the cap binds (uncapped, adaptive zooms above it):\n")
    print(C.table(["cap", "clips", "fit / adaptive, median", "range", "fit better on"],
                  [[c, len(r), C.median(r) if r else None, C.spread(r) if r else "-",
                    f"{sum(1 for x in r if x < 1)}/{len(r)}"] for c, r in ratios.items()], 3))
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    print(f"\nCommand: `{C.command(__name__, argv)}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
