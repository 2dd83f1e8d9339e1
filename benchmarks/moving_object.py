"""Residual jitter with a moving object that carries most of the tracked features, with and without rejection.

Synthetic clips (bench.synth) over a low-contrast background photograph, with a
textured patch (a second photograph, ``--object-size`` of the frame's shorter
side) moving on its own smooth path at up to 5-7 px/frame.  Each clip is
also rendered without the object, same shake and path.  For every clip the
table gives

* the share of the tracked features (the KLT channel on the frames) that lie on
  the object, from the object's known outline;
* the residual jitter (the high-frequency misalignment of each corrected frame
  against its ideal frame, ``bench.jitter.path_jitter``, cutoff 15 frames, output
  px) of the ``--preset``'s settings on the clip without the object, and on the
  clip with it: without rejection and with each ``--reject`` threshold
  (``reject_moving``, px).

The motions are estimated by steadyframe's analysis on the decoded-equivalent
frames (no codec in between) and the path planned as ``stabilize`` plans it.

    .venv/bin/python -m benchmarks moving_object             # 9 clips x 240 frames, under a minute
    .venv/bin/python -m benchmarks moving_object --quick     # 3 clips x 120 frames
    .venv/bin/python -m benchmarks moving_object --preset uav --reject 2   # the drone preset
"""

from __future__ import annotations

import itertools
import sys
import time
from types import SimpleNamespace

import cv2
import numpy as np

from . import _common as C
from . import _engine


def object_share(clip, channel: str = "klt") -> float:
    """Share of the channel's tracked points (in the earlier frame of each pair) inside the object."""
    from steadyframe.bench.synth import _apply
    from steadyframe.config import ChannelConfig
    from steadyframe.features import make_channel

    ch = make_channel(ChannelConfig(name=channel))
    w, h = clip.size
    ph, pw = clip.object_patch.shape[:2]
    corners = np.array([[0, 0], [pw, 0], [pw, ph], [0, ph]], float)
    on = total = 0
    prev_poly = None
    for i, img in enumerate(clip.shaky_frames()):
        corr = ch.step(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        if prev_poly is not None and len(corr.src):
            mask = np.zeros((h, w), np.uint8)
            cv2.fillConvexPoly(mask, np.round(prev_poly).astype(np.int32), 1)
            p = np.clip(np.round(corr.src).astype(int), [0, 0], [w - 1, h - 1])
            on += int(mask[p[:, 1], p[:, 0]].sum())
            total += len(p)
        prev_poly = _apply(clip.shaky_path[i] @ clip.object_path[i], corners)
    return on / total if total else float("nan")


def residual(clip, options: dict, preset: str = "default") -> tuple[float, int]:
    """(residual jitter px, frames whose fit fell back) of ``preset`` with ``options`` on the clip's frames."""
    from steadyframe.config import build_config

    cfg = build_config(preset, **options)
    frames = (SimpleNamespace(image=img, luma=None, time=i / clip.spec.fps)
              for i, img in enumerate(clip.shaky_frames()))
    reports = _engine.analyze(frames, cfg, clip.size)
    plan = _engine.plan(np.stack([r.motion for r in reports[1:]]), clip.size, cfg)
    return _engine.plan_residual(clip, plan), sum(1 for r in reports if r.fell_back)


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=240, help="frames per clip (default 240)")
    ap.add_argument("--quick", action="store_true", help="3 clips x 120 frames")
    ap.add_argument("--background", default="moon", help="background photograph (default moon)")
    ap.add_argument("--object-size", type=float, default=0.5,
                    help="object side, fraction of the frame's shorter side (default 0.5)")
    ap.add_argument("--reject", type=float, action="append", default=None, metavar="PX",
                    help="reject_moving threshold to run (repeatable; default 2)")
    ap.add_argument("--preset", default="default", help="steadyframe preset of every run (default: default)")
    args = ap.parse_args(argv)
    from steadyframe.bench.synth import SynthSpec, synthesize

    rejects = args.reject or [2.0]
    n = 120 if args.quick else args.frames
    paths = ["pan"] if args.quick else ["pan", "zoom", "rotate"]
    jitters = ["vibration", "impacts", "handheld"]
    head = ["clip", "features on object", "no object", "object, no rejection"] + \
        [f"object, reject {r:g} px (× no object)" for r in rejects]
    rows, t0 = [], time.perf_counter()
    print(f"# {C.command(__name__, argv)}\n# {C.environment()}")
    for k, (path, jit) in enumerate(itertools.product(paths, jitters)):
        spec = dict(photo=args.background, size=(640, 360), n_frames=n, path=path, jitter=jit,
                    intensity="medium", seed=700 + k, object_size=args.object_size)
        plain = synthesize(SynthSpec(**spec))
        moving = synthesize(SynthSpec(**spec, moving_object=True))
        share = object_share(moving)
        base, _ = residual(plain, {}, args.preset)
        cells = [f"{path} {jit}", f"{100 * share:.0f} %", C.fmt(base, 3)]
        for r in [0.0] + rejects:
            j, fb = residual(moving, {"reject_moving": r}, args.preset)
            text = C.fmt(j, 3)
            if r and base > 0:
                text += f" ({j / base:.2f}×)"
            cells.append(text + (f", {fb} fell back" if fb else ""))
        rows.append(cells)
        print(f"  {cells[0]}: done at {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    print(C.table(head, rows, digits=3))
    print(f"\n{len(rows)} clips, {n} frames each, {time.perf_counter() - t0:.0f} s; residual jitter in output px; "
          "(× no object): the residual with rejection over the one on the clip without the object")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
