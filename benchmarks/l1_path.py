"""The crop-constrained L1 path against the Gaussian path cropped to fit, at the same crop.

Feeds the *exact* inter-frame motions of synthetic clips with pans (and, with
``--paths``, other intended paths) to the path planner.  For each clip the
Gaussian path with ``--border crop`` (the least zoom its lightly smoothed
path needs, one zoom for the clip) gives the crop; the ``l1`` smoother then
plans its path under that same crop (``--crop-ratio`` = 1 / that zoom), with
its weights and with the paper's (the program otherwise the same).  Printed per clip: the residual jitter each
leaves (the high-frequency misalignment between each corrected frame and its
ideal frame, ``bench.jitter.path_jitter``, pixels), the zoom each applies,
and whether every corner of every output frame stays inside its input frame.

    .venv/bin/python -m benchmarks l1_path              # 18 pan clips x 300 frames
    .venv/bin/python -m benchmarks l1_path --quick      # 6 pan clips x 120 frames
"""

from __future__ import annotations

import itertools
import time
from types import SimpleNamespace

import numpy as np

from . import _common as C
from . import _engine


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--seeds", type=int, default=3, help="clips per jitter kind and intensity (default 3)")
    ap.add_argument("--paths", nargs="+", default=["pan"], help="intended paths (default: pan)")
    ap.add_argument("--quick", action="store_true", help="one seed, 120 frames")
    args = ap.parse_args(argv)
    if args.frames < 30 or args.seeds < 1:
        ap.error("--frames must be at least 30 and --seeds at least 1")
    from steadyframe.bench.synth import SynthSpec, synthesize
    from steadyframe.config import build_config
    from steadyframe.smoothing import l1_crop
    from steadyframe.warp import linear_scale, required_zoom

    n, seeds = (120, 1) if args.quick else (args.frames, args.seeds)
    t0 = time.perf_counter()
    rows, wins, paper_wins = [], 0, 0
    for path, jit, inten, seed in itertools.product(args.paths, ["vibration", "handheld", "impacts"],
                                                    ["medium", "high"], range(1, seeds + 1)):
        clip = synthesize(SynthSpec(n_frames=n, size=(640, 360), seed=seed, jitter=jit, intensity=inten, path=path))
        jg, pg = _engine.exact_residual(clip, build_config(border="crop"))
        crop = min(1.0, 1.0 / float(pg.zoom.max()))
        jl, pl = _engine.exact_residual(clip, build_config(smoother="l1", crop_ratio=crop, border="black"))
        # the paper's weights, the same program otherwise (what the engine runs, called directly)
        W = l1_crop.crop_constrained_path(clip.motions(), clip.size, crop, weights=l1_crop.PAPER_WEIGHTS)
        jp = _engine.plan_residual(clip, SimpleNamespace(correction=W))
        zp = float(np.mean(linear_scale(W)))
        inside = bool(np.all(required_zoom(pl.correction, clip.size) <= 1.0 + 1e-6))
        wins += jl < jg
        paper_wins += jp < jg
        rows.append([f"{path}/{jit}/{inten}/{seed}", float(pg.zoom.max()), jg, float(pl.zoom.mean()), jl, jl / jg,
                     inside, zp, jp])
    print(f"Residual jitter (px) at the same crop, exact motions, 640x360, {n} frames per clip\n")
    print(C.table(["clip", "gaussian + crop: zoom", "residual", "l1: zoom", "residual", "l1 / gaussian",
                   "l1 corners inside", "l1, paper's weights: zoom", "residual"], rows, 3))
    ratios = [r[5] for r in rows]
    print(f"\nl1 leaves less than gaussian + crop on {wins}/{len(rows)} clips (ratio median "
          f"{C.median(ratios):.2f}, range {C.spread(ratios)}); with the paper's weights on {paper_wins}/{len(rows)}.")
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    print(f"\nCommand: `{C.command(__name__, argv)}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
