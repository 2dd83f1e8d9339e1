"""``steadyframe bench accuracy``, ``steadyframe bench lowlight`` and ``steadyframe bench ablation``.

Added to the command line by :mod:`steadyframe.cli` (``_COMMAND_MODULES``).
Errors are :class:`~steadyframe.types.SteadyframeError` subclasses (one line,
printed by ``cli.main``); ``--json`` prints one JSON document on stdout.
"""

from __future__ import annotations

import json
import math
import sys

from .types import OptionError

__all__ = ["add_parsers"]


def _clean(o):
    """JSON-safe: NaN/inf -> None, tuples -> lists, numpy scalars -> Python."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if hasattr(o, "item") and not isinstance(o, (str, bytes)):
        try:
            o = o.item()
        except (ValueError, AttributeError):
            pass
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if hasattr(o, "__fspath__"):
        return str(o)
    return o


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OptionError(f"size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if not (32 <= w <= 4096 and 32 <= h <= 4096):
        raise OptionError(f"size must be 32..4096 px per side, got {text}")
    return w, h


def _progress(quiet: bool):
    if quiet or not sys.stderr.isatty():
        return None

    def p(done, total):
        if done == total or done % 20 == 0:
            print(f"\r  {done}/{total} estimations", end="\n" if done == total else "", file=sys.stderr, flush=True)

    return p


def _cmd_accuracy(args) -> int:
    from .bench import accuracy as A

    size = _size(args.size)
    if not 1 <= args.runs <= 1000:
        raise OptionError(f"runs must be 1..1000, got {args.runs}")
    tfs = A.transforms(args.design)
    channels = args.channel or None
    if args.images:
        images = A.images_from_dir(args.images, size, tfs)
    else:
        images = A.default_images(size, tfs)
    res = A.run_accuracy(images, channels, runs=args.runs, seed=args.seed, design=args.design,
                         estimator=args.estimator, matcher=args.matcher, ratio=args.ratio,
                         noise=args.noise, size=size, progress=_progress(args.quiet or args.json),
                         protocol=args.protocol)
    if args.plot:
        res["plots"] = A.write_plots(res, args.plot)
    if args.json:
        print(json.dumps(_clean(res)))
        return 0
    print(A.format_report(res))
    for name, path in res.get("plots", {}).items():
        print(f"  plot {name:<18} {path}")
    return 0


def _cmd_lowlight(args) -> int:
    from .bench import lowlight as L

    opts = {"channel": args.channel} if args.channel else {}
    rows = []
    if not args.video or args.synthetic:
        for lamp in args.lamp or ("moving",):
            for j in args.jitter or ("vibration",):
                rows.append(L.run_lowlight(None, size=_size(args.size), n_frames=args.frames, seed=args.seed,
                                           jitter=j, lamp=lamp, **opts))
    for v in args.video or ():
        rows.append(L.run_lowlight(v, max_frames=args.frames, **opts))
    if args.json:
        print(json.dumps(_clean(rows)))
    else:
        print(L.format_lowlight(rows))
    return 0


def _cmd_scenes(args) -> int:
    from .bench.lowtexture import write_low_texture_set

    for p in write_low_texture_set(args.folder, args.clip or (), seed=args.seed, per_clip=args.per_clip):
        print(p)
    return 0


def _cmd_ablation(args) -> int:
    from .bench import ablation as B

    size = _size(args.size)
    clips = B.DEFAULT_CLIPS
    if args.clips:
        known = dict(B.DEFAULT_CLIPS)
        bad = [c for c in args.clips if c not in known]
        if bad:
            raise OptionError(f"unknown clip {bad[0]!r}; choose from: {', '.join(known)}")
        clips = tuple((c, known[c]) for c in args.clips)

    def progress(msg):
        if not (args.quiet or args.json) and sys.stderr.isatty():
            print(f"  {msg}", file=sys.stderr, flush=True)

    res = B.run_ablation(args.channel or ("orb",), clips, size=size, n_frames=args.frames,
                         photo=args.photo, seed=args.seed, progress=progress)
    if args.json:
        print(json.dumps(_clean(res)))
    else:
        print(B.format_ablation(res))
    return 0


def add_parsers(sub) -> None:
    """Add ``bench`` (with ``accuracy`` and ``ablation``) to the subparsers ``sub``."""
    from .features import CHANNELS
    from .motion import ESTIMATORS
    from .bench.ablation import ABLATION_ROWS, DEFAULT_CLIPS
    from .bench.accuracy import PROTOCOLS

    b = sub.add_parser("bench", help="ground-truth benchmarks (seed protocols)")
    bsub = b.add_subparsers(dest="bench_command", metavar="BENCH", parser_class=type(b))
    bsub.required = True

    a = bsub.add_parser("accuracy", help="motion-accuracy protocol of 'Feature Matching-Based Algorithm: A Comprehensive Comparative Analysis for Video Stabilization' on photographs")
    a.add_argument("--channel", action="append", choices=CHANNELS.names(),
                   help="channel to test (repeatable; default: all)")
    a.add_argument("--runs", type=int, default=5, help="repeated runs, RNG seeds seed..seed+N-1 (default: %(default)s)")
    a.add_argument("--seed", type=int, default=0, help="first RNG seed (default: %(default)s)")
    a.add_argument("--estimator", default="rigid2pt", choices=ESTIMATORS.names(),
                   help="robust estimator, model rigid (default: %(default)s, as in the comparative study)")
    a.add_argument("--matcher", default="flann", choices=["bf", "flann"], help="descriptor matcher (default: %(default)s)")
    a.add_argument("--ratio", type=float, default=0.7, help="Lowe ratio (default: %(default)s, as in the comparative study)")
    a.add_argument("--design", default="paired", choices=["paired", "separate"],
                   help="paired: (Tx, Ty) together as in the comparative study's tables; separate: Tx, Ty alone (default: %(default)s)")
    a.add_argument("--protocol", default="improved", choices=list(PROTOCOLS),
                   help="improved: all matches, Lucas-Kanade refined, wrong fits counted as failures; published: "
                        "the comparative study as published (best 100 matches, no refinement, wrong fits in the "
                        "means) (default: %(default)s)")
    a.add_argument("--noise", type=float, default=0.0, help="sensor noise sigma added per run (default: 0)")
    a.add_argument("--size", default="640x480", help="image size WxH (default: %(default)s)")
    a.add_argument("--images", metavar="DIR", help="run on the photographs in DIR instead of the built-in set")
    a.add_argument("--plot", metavar="DIR", help="write figures like the comparative study's Figs 5.4-5.6 into DIR")
    a.add_argument("--json", action="store_true", help="print records and summary as one JSON document")
    a.add_argument("--quiet", "-q", action="store_true", help="no progress")
    a.set_defaults(func=_cmd_accuracy)

    ll = bsub.add_parser("lowlight", help="high-frequency jitter removed in low light, with a moving lamp")
    ll.add_argument("--video", action="append", metavar="PATH",
                    help="also (or, without --synthetic, only) measure this video's first --frames frames "
                         "(repeatable)")
    ll.add_argument("--synthetic", action="store_true", help="measure the synthetic lamp clip as well as --video")
    ll.add_argument("--frames", type=int, default=120, help="frames per clip (default: %(default)s)")
    ll.add_argument("--size", default="480x272", help="synthetic clip size WxH (default: %(default)s)")
    ll.add_argument("--seed", type=int, default=0, help="synthesis seed (default: %(default)s)")
    ll.add_argument("--jitter", action="append", choices=["vibration", "impacts", "handheld"],
                    help="shake of the synthetic clip (repeatable; default: vibration)")
    ll.add_argument("--lamp", action="append", choices=["moving", "fixed"],
                    help="synthetic lamp moving over the picture, or fixed in the frame like a robot's "
                         "headlamp (repeatable; default: moving)")
    ll.add_argument("--channel", choices=CHANNELS.names(), help="channel (default: the default settings')")
    ll.add_argument("--json", action="store_true", help="print the rows as one JSON document")
    ll.set_defaults(func=_cmd_lowlight)

    sc = bsub.add_parser("scenes", help="write low-feature test photographs (for bench accuracy --images)")
    sc.add_argument("folder", metavar="DIR", help="folder to write the PNG files into")
    sc.add_argument("--clip", action="append", metavar="VIDEO",
                    help="also cut the least textured frames of this video (repeatable)")
    sc.add_argument("--per-clip", type=int, default=2, help="frames cut per video (default: %(default)s)")
    sc.add_argument("--seed", type=int, default=0, help="synthesis seed (default: %(default)s)")
    sc.set_defaults(func=_cmd_scenes)

    r = bsub.add_parser("ablation", help="detector refinements of the mine-rescue robot stabilizer's ablation (its Table 4) on the synthetic suite")
    r.add_argument("--channel", action="append", choices=sorted(ABLATION_ROWS),
                   help="channel (repeatable; default: orb)")
    r.add_argument("--clips", nargs="+", metavar="CLIP",
                   help=f"clips of the suite (default: all: {', '.join(n for n, _ in DEFAULT_CLIPS)})")
    r.add_argument("--frames", type=int, default=90, help="frames per clip (default: %(default)s)")
    r.add_argument("--size", default="640x360", help="frame size WxH (default: %(default)s)")
    r.add_argument("--photo", default="astronaut", help="scene photograph (default: %(default)s)")
    r.add_argument("--seed", type=int, default=0, help="synthesis seed (default: %(default)s)")
    r.add_argument("--json", action="store_true", help="print the table as one JSON document")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress")
    r.set_defaults(func=_cmd_ablation)
