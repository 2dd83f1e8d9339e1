"""``steadyframe train superpoint``: adapt the SuperPoint channel to a user's own footage.

Added to the command line by :mod:`steadyframe.cli` (``_COMMAND_MODULES``).
It runs :mod:`steadyframe.features.superpoint.train` on pictures from the
user's folder or video, starting from the weights that ship with steadyframe
(or ``--init``), the way the mine-rescue paper adapted its network to mine video.
"""

from __future__ import annotations

from pathlib import Path

from .types import InputError, OptionError

__all__ = ["add_parsers"]


def _cmd_superpoint(args) -> int:
    from .features.superpoint import DEFAULT_WEIGHTS, require_torch

    if bool(args.images) == bool(args.video):
        raise OptionError("give exactly one of --images DIR or --video FILE")
    src = Path(args.images or args.video)
    if not src.exists():
        raise InputError(f"{src}: no such {'folder' if args.images else 'file'}")
    if args.steps < 1 or args.batch < 1 or args.minutes < 0 or args.max_frames < 1:
        raise OptionError("--steps, --batch and --max-frames must be >= 1, --minutes >= 0")
    out = Path(args.out)
    if not out.parent.exists():
        raise InputError(f"cannot write {out}: directory {out.parent} does not exist")
    init = args.init or (str(DEFAULT_WEIGHTS) if DEFAULT_WEIGHTS.is_file() else "")
    if not init and not args.teacher:
        raise OptionError("no shipped superpoint weights to start from: pass --init FILE or --teacher aliked-n16")
    if init and not Path(init).is_file():
        raise InputError(f"{init}: no such weights file")
    require_torch("training the superpoint channel")
    from .features.superpoint import train

    argv = ["--out", str(out), "--joint-steps", str(args.steps), "--batch", str(args.batch),
            "--threads", str(args.threads), "--max-frames", str(args.max_frames),
            "--adapt-images", str(args.adapt_images), "--minutes", str(args.minutes),
            "--checkpoint-every", "0", "--lr", str(args.lr), "--seed", str(args.seed)]
    argv += ["--images", str(src)] if args.images else ["--video", str(src)]
    if init:
        argv += ["--init", init]
    if args.teacher:
        argv += ["--teacher", args.teacher, "--pool", str(args.adapt_images)]
    return train.main(argv)


def add_parsers(sub) -> None:
    t = sub.add_parser("train", help="train or adapt a learned channel")
    tsub = t.add_subparsers(dest="what", metavar="CHANNEL")
    tsub.required = True
    p = tsub.add_parser("superpoint", help="fine-tune SuperPoint on your own images or video")
    p.add_argument("--images", default="", metavar="DIR", help="folder of images to train on")
    p.add_argument("--video", default="", metavar="FILE", help="video to train on (frames spread over it)")
    p.add_argument("--out", required=True, help="weights to write (.pt); use with --weights / weights= (they run on "
                   "onnxruntime after an export on the fly, which needs PyTorch; "
                   "python -m steadyframe.features.superpoint.export_onnx writes an .onnx that does not)")
    p.add_argument("--init", default="", help="start from these weights (default: the shipped ones)")
    p.add_argument("--teacher", default="", help="label your pictures with a pretrained channel "
                   "(aliked-n16; needs the aliked extra) instead of homographic adaptation")
    p.add_argument("--steps", type=int, default=300, help="training steps (default 300)")
    p.add_argument("--minutes", type=float, default=0.0, help="stop after this many minutes (0: no limit)")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-4, help="learning rate (default 1e-4: fine-tuning)")
    p.add_argument("--threads", type=int, default=2, help="CPU threads for PyTorch")
    p.add_argument("--max-frames", type=int, default=300, help="pictures taken from the source")
    p.add_argument("--adapt-images", type=int, default=64,
                   help="crops pseudo-labelled before training (default 64)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_superpoint)
