"""The ``steadyframe`` command line: a thin layer over :mod:`steadyframe.api`.

Every failure the user can cause prints one line, ``steadyframe: error: ...``,
and exits with status 2 (bad options) or 1 (bad input, unwritable output).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Sequence

from .types import OptionError, SteadyframeError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"steadyframe: error: {message.splitlines()[0]}\n")


def _choices():
    from .features import CHANNELS
    from .motion import ESTIMATORS
    from .smoothing import SMOOTHERS
    from .config import PRESETS

    return CHANNELS.names(), ESTIMATORS.names(), SMOOTHERS.names(), list(PRESETS)


def _add_stabilize_options(p: argparse.ArgumentParser) -> None:
    channels, estimators, smoothers, presets = _choices()
    g = p.add_argument_group("pipeline")
    g.add_argument("--preset", default="default", choices=presets, help="named settings (default: %(default)s)")
    g.add_argument("--channel", choices=channels, help="feature channel (default: klt)")
    g.add_argument("--model", choices=["translation", "rigid", "similarity", "affine", "homography"],
                   help="motion model (default: similarity)")
    g.add_argument("--estimator", choices=estimators, help="robust estimator (default: ransac)")
    g.add_argument("--smoother", choices=smoothers, help="path smoother (default: gaussian)")
    g.add_argument("--strength", "--radius", dest="radius", type=int, metavar="FRAMES",
                   help="smoothing radius in frames (default: 30)")
    g.add_argument("--lookahead", type=int, metavar="FRAMES",
                   help="smooth causally with this many future frames (default: whole clip)")
    g.add_argument("--border", choices=["black", "replicate", "reflect", "crop", "adaptive"],
                   help="border policy (default: black)")
    g.add_argument("--max-zoom", type=float, help="largest crop zoom (default: 1.5)")
    g.add_argument("--scale", type=float, help="analysis scale in (0, 1] (default: from --analysis-width)")
    g.add_argument("--analysis-width", type=int, metavar="PX",
                   help="longer side of the analysis frame (default: 480)")
    g.add_argument("--ratio", type=float, help="Lowe ratio for descriptor matching (default: 0.8)")
    g.add_argument("--matcher", choices=["bf", "flann"], help="descriptor matcher (default: bf)")
    g.add_argument("--top-n", type=int, help="keep the N best matches (default: all)")
    g.add_argument("--reject-moving", type=float, metavar="PX",
                   help="drop matches departing from the dominant motion by more than PX")
    g.add_argument("--threshold", type=float, metavar="PX", help="RANSAC inlier threshold (default: 2)")
    g.add_argument("--codec", choices=["h264", "ffv1", "mjpeg", "hevc"], help="output codec (default: h264)")
    g.add_argument("--crf", type=int, help="h264/hevc quality, 0-51 (default: 20)")
    g.add_argument("--no-audio", dest="keep_audio", action="store_false", default=None,
                   help="drop the audio stream")
    d = p.add_argument_group("learned channels (superpoint, aliked)")
    d.add_argument("--weights", metavar="FILE", help="superpoint weights (default: the shipped ones); "
                   "aliked: the model name (aliked-n16, aliked-t16)")
    d.add_argument("--hybrid-interval", type=int, metavar="N",
                   help="superpoint: run the network every N frames, track with KLT in between")
    d.add_argument("--deep-width", type=int, metavar="PX", help="network input width (default: the analysis width)")
    d.add_argument("--deep-runtime", choices=["torch", "onnx"], help="superpoint: PyTorch or onnxruntime")
    o = p.add_argument_group("outputs")
    o.add_argument("--transforms", metavar="FILE", help="write the transforms log (.jsonl or .csv)")
    o.add_argument("--from-transforms", metavar="FILE", help="re-render from a transforms log, skipping analysis")
    o.add_argument("--panels", metavar="FILE", help="write a four-panel comparison video")
    o.add_argument("--plot", metavar="FILE", help="write the trajectory plot (PNG)")
    o.add_argument("--json", action="store_true", help="print the summary as one JSON document")
    o.add_argument("--quiet", "-q", action="store_true", help="no progress bar")


_OPTION_KEYS = ("channel", "model", "estimator", "smoother", "radius", "lookahead", "border", "max_zoom",
                "scale", "analysis_width", "ratio", "matcher", "top_n", "reject_moving", "threshold", "codec", "crf", "keep_audio",
                "weights", "hybrid_interval", "deep_width", "deep_runtime")


def _progress_bar(quiet: bool):
    if quiet or not sys.stderr.isatty() and not _force_progress():
        return None, lambda: None
    from tqdm import tqdm

    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total):
        bar = bars.get(stage)
        if bar is None:
            for b in bars.values():
                b.close()
            bar = bars[stage] = tqdm(total=total, desc=f"{stage:>8}", unit="frame", leave=False,
                                     file=sys.stderr, dynamic_ncols=True)
        bar.update(done - bar.n)

    def close():
        for b in bars.values():
            b.close()

    return progress, close


def _force_progress() -> bool:
    import os

    return os.environ.get("STEADYFRAME_PROGRESS") == "1"


def _print_summary(s: dict) -> None:
    counts = ", ".join(f"{k} {v}" for k, v in s.get("status_counts", {}).items())
    lines = [
        f"stabilized {s['frames']} frames -> {s['output']} ({s['frames_out']} written)",
        f"  speed        {s['fps']} fps ({s['seconds']} s), channel {s['channel']}",
        f"  features     {s['mean_keypoints']} keypoints, {s['mean_inliers']} inliers per frame (mean)",
        f"  fallbacks    {s['fell_back']} frames ({counts})",
        f"  motion       {s['motion_intensity']} intensity, {s['mean_displacement_px']} px mean inter-frame shift",
        f"  shake        roughness {s['roughness_in_px']} -> {s['roughness_out_px']} px/frame^2 "
        f"(RMS second difference of the camera path), mean correction {s['mean_correction_px']} px",
    ]
    if s.get("max_zoom", 1.0) > 1.0:
        lines.append(f"  crop zoom    up to {s['max_zoom']}x")
    for kind, path in s.get("outputs", {}).items():
        if kind != "video":
            lines.append(f"  {kind:<12} {path}")
    if s.get("decode_errors"):
        lines.append(f"  warning      {len(s['decode_errors'])} decode problem(s): {s['decode_errors'][0]}")
    print("\n".join(lines))


def _cmd_stabilize(args) -> int:
    from .api import stabilize

    opts = {k: getattr(args, k) for k in _OPTION_KEYS}
    progress, close = _progress_bar(args.quiet or args.json)
    try:
        res = stabilize(args.input, args.output, preset=args.preset, transforms=args.transforms,
                        panels=args.panels, plot=args.plot, from_transforms=args.from_transforms,
                        progress=progress, **opts)
    finally:
        close()
    if args.json:
        print(json.dumps(res.summary, indent=2))
    else:
        _print_summary(res.summary)
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    progress, close = _progress_bar(args.quiet or args.json)
    try:
        result = run_demo(args.output, frames=args.frames, progress=progress)
    finally:
        close()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"steadyframe demo: a shaky clip synthesized from the photograph '{result['photo']}' "
          f"({result['width']}x{result['height']}, {result['frames']} frames, {result['jitter']} jitter, "
          f"{result['intensity']} intensity)")
    print(f"  residual jitter   {result['jitter_before_px']:.3f} px before -> "
          f"{result['jitter_after_px']:.3f} px after ({result['jitter_removed_pct']:.1f} % removed)")
    print(f"  speed             {result['fps']} fps end to end, channel {result['channel']}")
    print(f"  written to        {result['folder']}")
    for name, path in result["files"].items():
        print(f"    {name:<16} {path}")
    return 0


#: modules that add subcommands: each defines ``add_parsers(subparsers)`` and sets
#: ``func`` on its parsers; errors are SteadyframeError subclasses, as here.
_COMMAND_MODULES: tuple[str, ...] = ("._cli_measure", "._cli_live", "._cli_bench", "._cli_train")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="steadyframe", description="Video stabilization for shaky robot, drone and handheld footage.")
    parser.add_argument("--version", action="version", version=f"steadyframe {__version__}")
    parser.add_argument("--verbose", "-v", action="store_true", help="log diagnostics to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("stabilize", help="stabilize a video file")
    p.add_argument("input", help="input video file or image folder")
    p.add_argument("output", help="output video (.mp4, .mov or .mkv)")
    _add_stabilize_options(p)
    p.set_defaults(func=_cmd_stabilize)

    d = sub.add_parser("demo", help="stabilize a built-in synthetic shaky clip with known ground truth")
    d.add_argument("--output", "-o", default="steadyframe-demo", help="folder to write into (default: %(default)s)")
    d.add_argument("--frames", type=int, default=240, help="clip length in frames (default: %(default)s)")
    d.add_argument("--json", action="store_true", help="print the result as one JSON document")
    d.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)

    # further command groups live in their own modules, each with add_parsers(sub)
    import importlib

    for mod in _COMMAND_MODULES:
        importlib.import_module(mod, __package__).add_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="steadyframe: %(levelname)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except OptionError as exc:
        print(f"steadyframe: error: {exc}", file=sys.stderr)
        return 2
    except SteadyframeError as exc:
        print(f"steadyframe: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("steadyframe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
