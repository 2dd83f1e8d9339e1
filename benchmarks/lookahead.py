"""Residual jitter and zoom of the default with a bounded lookahead (pipes, live), against the whole clip.

Feeds the *exact* inter-frame motions of synthetic clips (bench.synth) to the
path follower with each lookahead, as a stream read once would (``--lookahead
N``, ``steadyframe live``), so the table isolates what the bounded lookahead
costs: the residual is the high-frequency misalignment between each corrected
frame and its ideal frame (``bench.jitter.path_jitter``, cutoff 15 frames), in
output pixels, the same figure the framing benchmark reports for steadyframe's
own runs.  ``whole clip`` is a file's result; a pipe read once looks
``one_pass_lookahead`` frames ahead (with ``--options border=adaptive`` that
reproduces the whole clip's plan exactly; the default ``fit`` plans in the
model-predictive form there).

    .venv/bin/python -m benchmarks lookahead            # 12 clips x 300 frames, about a minute
    .venv/bin/python -m benchmarks lookahead --quick    # 4 clips x 120 frames
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from . import _common as C
from . import _engine

LOOKAHEADS = (15, 30, 45, 60, 90, 120, 180)


def residual(clip, cfg) -> tuple[float, float]:
    """(residual jitter px, mean zoom) of ``cfg``'s plan from the clip's exact motions."""
    jitter, plan = _engine.exact_residual(clip, cfg)
    return jitter, float(np.mean(plan.zoom))


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--quick", action="store_true", help="4 clips x 120 frames")
    ap.add_argument("--options", default="", metavar="OPT=VAL,...",
                    help="steadyframe flat options for every run (default: the defaults)")
    args = ap.parse_args(argv)
    from steadyframe.bench.synth import SynthSpec, synthesize
    from steadyframe.config import build_config
    from steadyframe.engine import one_pass_lookahead

    opts = C.parse_variant(f"x={args.options}")[1] if args.options else {}
    base = build_config(**opts)
    exact = one_pass_lookahead(base)
    n = 120 if args.quick else args.frames
    jitters = ["impacts", "handheld"] if args.quick else ["vibration", "impacts", "handheld"]
    clips = {}
    for k, (jit, inten, path) in enumerate(itertools.product(jitters, ["medium", "high"], ["static", "pan"])):
        if args.quick and inten == "medium":
            continue
        clips[f"{jit} {inten} {path}"] = synthesize(SynthSpec(n_frames=n, size=(640, 360), seed=400 + k, jitter=jit,
                                                              intensity=inten, path=path))
    rows = [(str(la), la) for la in LOOKAHEADS if exact is None or la < exact]
    if exact is not None:
        rows.append((f"{exact} (a pipe's)", exact))
    rows.append(("whole clip", None))
    t0 = time.perf_counter()
    table = {name: [residual(clip, build_config(**opts, lookahead=la)) for clip in clips.values()]
             for name, la in rows}
    names = list(clips)
    print(f"## Bounded lookahead: residual jitter (px) and mean zoom, exact motions, 640x360, {n} frames per clip\n")
    print(C.environment())
    print(f"Settings: {args.options or 'the defaults'}.\n")
    print("| lookahead (frames) | mean jitter | mean zoom | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for name, vals in table.items():
        jit = [v[0] for v in vals]
        print(f"| {name} | {np.mean(jit):.3f} | {np.mean([v[1] for v in vals]):.3f} | "
              + " | ".join(f"{v:.3f}" for v in jit) + " |")
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    print(f"\nCommand: `{C.command(__name__, argv)}`")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
