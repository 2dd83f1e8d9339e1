"""Stabilize every .mp4 clip in a folder of real shaky footage and tabulate what happened.

Real footage has no ground truth, so the table reports what the run itself
measures: frames in and out, end-to-end fps, mean inliers, frames that fell
back (and how), the motion-intensity class, and the camera path's roughness
(RMS second difference of the frame centre, px/frame^2) before and after.

    .venv/bin/python -m benchmarks real_clips [--data DIR] [--channel klt] [--preset default] [--analysis-width PX]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from . import _common as C


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--data", type=Path, default=C.real_data_dir(),
                    help="folder of .mp4 clips (default %(default)s)")
    ap.add_argument("--channel", default=None, help="feature channel (default: the preset's)")
    ap.add_argument("--preset", default="default", help="settings preset (default default)")
    ap.add_argument("--analysis-width", type=int, default=None, metavar="PX",
                    help="longer side of the analysis frame (default: the preset's)")
    args = ap.parse_args(argv)
    from steadyframe.api import stabilize
    from steadyframe.types import SteadyframeError

    clips = sorted(args.data.glob("*.mp4"))
    if not clips:
        print(f"no .mp4 clips in {args.data} (give the folder with --data)")
        return 0
    print(f"preset {args.preset}, channel {args.channel or 'preset default'}\n")
    print(f"Command: `{C.command(__name__, argv)}`\n")
    print("| clip | size | frames in/out | fps | inliers | fell back | intensity | roughness in -> out |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            try:
                r = stabilize(clip, Path(tmp) / "out.mp4", preset=args.preset, channel=args.channel,
                              analysis_width=args.analysis_width)
            except SteadyframeError as exc:
                print(f"| {clip.name} | error: {exc} |")
                continue
            s = r.summary
            fb = ", ".join(f"{k} {v}" for k, v in s["status_counts"].items() if k not in ("ok", "first")) or "-"
            print(f"| {clip.name} | {s['size']} | {s['frames']}/{s['frames_out']} "
                  f"| {s['fps']} | {s['mean_inliers']} | {s['fell_back']} ({fb}) | {s['motion_intensity']} "
                  f"| {s['roughness_in_px']} -> {s.get('roughness_out_px', s.get('path_roughness_out_px'))} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
