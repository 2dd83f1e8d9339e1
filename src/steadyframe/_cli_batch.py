"""The ``batch`` command: stabilize many recordings on Dask, and report on a batch.

``steadyframe batch IN... --out DIR`` stabilizes files, folders and list files
(``@list.txt``) into DIR with the settings and presets of ``stabilize``;
``steadyframe batch report DIR`` writes ``report.html`` and ``report.csv`` there.
Added to ``steadyframe`` by :func:`add_parsers` (see ``cli._COMMAND_MODULES``).
"""

from __future__ import annotations

import json

from .types import OptionError

__all__ = ["add_parsers"]

_EPILOG = """\
inputs: video files, folders (searched recursively for video files; --include and
--exclude filter them) and list files (@list.txt: a path a line, relative to the
list file). A folder's layout is mirrored under --out; outputs that would share a
name keep their input's extension (x.mov.mp4) or get a counter (x-2.mp4).
A manifest (steadyframe-batch.sqlite) in --out records every file as it finishes;
--resume skips files already finished with the same content and settings.

`steadyframe batch report DIR` writes DIR/report.html and DIR/report.csv over the
batch in DIR (give a folder named "report" as ./report).
"""


def add_parsers(sub) -> None:
    """Register ``batch`` on the subparsers ``sub``."""
    import argparse

    from ._cli_options import add_pipeline_options

    p = sub.add_parser("batch", help="stabilize many recordings on a local or Dask cluster; `batch report DIR`",
                       description="Stabilize many recordings, on this machine or a Dask cluster.",
                       epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="IN", help="video file, folder or @list file (or: report DIR)")
    b = p.add_argument_group("batch")
    b.add_argument("--out", "-o", metavar="DIR", help="output folder (required, except for `batch report`)")
    b.add_argument("--include", action="append", default=[], metavar="GLOB",
                   help="take only files of searched folders matching GLOB (path relative to the folder, or "
                        "name; repeatable; default: common video extensions)")
    b.add_argument("--exclude", action="append", default=[], metavar="GLOB",
                   help="leave out files of searched folders matching GLOB (repeatable)")
    b.add_argument("--container", choices=["mp4", "mkv", "mov"], default="mp4",
                   help="container of the outputs (default: %(default)s)")
    b.add_argument("--resume", action="store_true",
                   help="skip files already finished with the same content and settings")
    b.add_argument("--retry-failed", action="store_true",
                   help="with --resume, stabilize again the files that failed before")
    b.add_argument("--dry-run", action="store_true", help="list what would be done, write nothing")
    b.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="submit to an existing Dask cluster, e.g. tcp://HOST:8786 (workers need the package "
                        "and the files on shared storage)")
    b.add_argument("--split", type=int, default=1, metavar="N",
                   help="cut each long file into N segments that several workers stabilize (default: 1, no cut)")
    b.add_argument("--split-min-frames", type=int, default=9000, metavar="FRAMES",
                   help="files this long or longer are cut by --split (default: %(default)s, 5 min at 30 fps)")
    b.add_argument("--measure", action="store_true", help="measure the motion left in every output video")
    b.add_argument("--json", action="store_true", help="print the result as one JSON document")
    b.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    add_pipeline_options(p)
    p.set_defaults(func=_cmd_batch)


def _cmd_batch(args) -> int:
    if args.inputs[0] == "report":
        return _cmd_report(args)
    from ._cli_options import pipeline_options
    from .batch import plan_batch, run_batch

    if not args.out:
        raise OptionError("batch needs --out DIR, the output folder")
    if args.workers is not None and args.workers < 1:
        raise OptionError(f"--workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise OptionError("--workers sizes the local cluster; it cannot be combined with --scheduler")
    if args.split < 1 or args.split_min_frames < 2:
        raise OptionError("--split must be at least 1 and --split-min-frames at least 2")
    opts = {k: v for k, v in pipeline_options(args).items() if v is not None}
    common = dict(preset=args.preset, options=opts, include=args.include, exclude=args.exclude,
                  container=args.container, resume=args.resume, measure=args.measure,
                  retry_failed=args.retry_failed)
    if args.dry_run:
        planned, digest = plan_batch(args.inputs, args.out, **common)
        todo = [p for p in planned if not p.skip]
        if args.json:
            print(json.dumps({"settings": digest, "out": args.out, "files": [
                {"input": p.item.source, "output": p.item.output, "skip": p.skip} for p in planned]}, indent=2))
            return 0
        for p in planned:
            print(f"{'skip' if p.skip else 'run '}  {p.item.source} -> {p.item.output}")
        print(f"{len(todo)} to stabilize, {len(planned) - len(todo)} already finished (dry run: nothing written)")
        return 0
    res = run_batch(args.inputs, args.out, scheduler=args.scheduler, workers=args.workers,
                    quiet=args.quiet or args.json, split=args.split, split_min_frames=args.split_min_frames,
                    **common)
    if args.json:
        print(json.dumps({"out": res.out_dir, "manifest": res.manifest, "done": res.done, "failed": res.failed,
                          "skipped": res.skipped, "frames": res.frames, "seconds": res.seconds,
                          "failures": [{"input": s, "error": e} for s, e in res.failures]}, indent=2))
    else:
        print(f"batch: {res.done} stabilized, {res.failed} failed, {res.skipped} skipped "
              f"({res.frames} frames in {res.seconds} s) -> {res.out_dir}")
        for src, err in res.failures:
            print(f"  failed  {err if err.startswith(src) else f'{src}: {err}'}")
        print(f"  manifest {res.manifest}")
    return 1 if res.failures else 0


def _cmd_report(args) -> int:
    from .batch import write_report

    if len(args.inputs) != 2:
        raise OptionError("usage: steadyframe batch report DIR")
    html_path, csv_path = write_report(args.inputs[1])
    if args.json:
        print(json.dumps({"html": str(html_path), "csv": str(csv_path)}, indent=2))
    else:
        print(f"report: {html_path}\n        {csv_path}")
    return 0
