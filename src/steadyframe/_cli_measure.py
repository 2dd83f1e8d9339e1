"""Measurement commands of the command line: ``synth`` and ``evaluate``.

Added to ``steadyframe`` by :func:`add_parsers` (see ``cli._COMMAND_MODULES``).
Conventions as in :mod:`steadyframe.cli`: failures the user can cause raise
:class:`~steadyframe.types.SteadyframeError` subclasses (one-line message,
status 1, or 2 for bad options); ``--json`` prints exactly one JSON document on
stdout (no NaN: undefined values are ``null``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .types import OptionError, OutputError

__all__ = ["add_parsers"]


# --------------------------------------------------------------------------- helpers

def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not m:
        raise OptionError(f"--size must look like WIDTHxHEIGHT (e.g. 640x360), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def _dumps(doc) -> str:
    # allow_nan=False: a NaN reaching here is a bug; fail loudly rather than print invalid JSON
    return json.dumps(doc, indent=2, allow_nan=False)


def _progress(quiet: bool):
    from .cli import _progress_bar

    return _progress_bar(quiet)


def _fmt(v, spec=".3f", unit="") -> str:
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    return f"{v:{spec}}{unit}"


# --------------------------------------------------------------------------- synth

def _cmd_synth(args) -> int:
    from .bench.synth import SynthSpec, synthesize, write_clip
    from .metrics import motion_displacements, motion_intensity

    spec = SynthSpec(photo=args.photo, size=_size(args.size), n_frames=args.frames, fps=args.fps,
                     path=args.path, jitter=args.jitter, intensity=args.intensity,
                     low_light=args.low_light, noise=args.noise, blur=args.blur,
                     moving_object=args.moving_object, seed=args.seed)
    out = Path(args.outdir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"cannot write into {out}: it is a file, not a folder")
    clip = synthesize(spec)
    paths = write_clip(clip, out, codec=args.codec)
    stats = clip.stats()
    shake = stats["mean_centre_step_px"]
    total = float(motion_displacements(clip.motions(), (spec.size[1], spec.size[0])).mean())
    doc = {
        "folder": str(out),
        "files": {k: str(v) for k, v in paths.items()},
        "spec": spec.to_dict(),
        "codec": args.codec,
        "shake_mean_displacement_px": round(shake, 6),
        "intensity": motion_intensity(shake),
        "mean_displacement_px": round(total, 6),
        "stats": {k: round(v, 6) for k, v in stats.items()},
    }
    if args.json:
        print(_dumps(doc))
        return 0
    w, h = spec.size
    print(f"synthesized {spec.n_frames} frames {w}x{h} at {spec.fps:g} fps from '{spec.photo}': "
          f"{spec.path} path, {spec.jitter} jitter")
    print(f"  shake        {shake:.3f} px mean inter-frame displacement (frame centre) -> "
          f"{doc['intensity']} intensity (asked: {spec.intensity})")
    print(f"  total motion {total:.3f} px mean inter-frame displacement incl. the intentional path")
    for k in ("shaky", "ideal", "truth"):
        print(f"  {k:<12} {paths[k]}")
    return 0


# --------------------------------------------------------------------------- evaluate

def _check_report_dir(d: str) -> Path:
    """The report folder, checked before any work; created only when the report is written."""
    from .io import ensure_folder

    return ensure_folder(d, "report folder", create=False)


def _print_eval(r: dict, report: str | None) -> None:
    v, ref, cmp_, b, j = r["video"], r["reference"], r["comparison"], r["bundled"], r["residual_jitter"]
    print(f"evaluated {r['frames']} frames of {r['inputs']['video']['path']}"
          + (f" against {r['inputs']['reference']['path']}" if ref else ""))
    rows = [
        ("inter-frame PSNR (ITF)", lambda c: _fmt(c["itf_db"], ".2f", " dB")),
        ("inter-frame SSIM", lambda c: _fmt(c["interframe"]["ssim_mean"], ".4f")),
        ("inter-frame MSE", lambda c: _fmt(c["interframe"]["mse_mean"], ".1f")),
        ("ITF, whole frame", lambda c: _fmt(c["itf_whole_frame_db"], ".2f", " dB")),
        ("roughness (on frames)", lambda c: _fmt(c["output_motion"]["roughness_px"], ".3f",
                                                 " px/f²")),
        ("high-freq. jitter", lambda c: _fmt(c["output_motion"]["hf_jitter_px"], ".3f", " px")),
        ("motion", lambda c: f"{_fmt(c['motion']['mean_displacement_px'], '.2f', ' px')} "
                             f"({c['motion']['intensity'] or 'n/a'})"),
        ("edge density", lambda c: _fmt(c["edge_density_mean"], ".4f")),
        ("sharpness (Lap. var)", lambda c: _fmt(c["sharpness_mean"], ".1f")),
        ("border fill", lambda c: _fmt(100 * c["black_border_mean"] if c["black_border_mean"] is not None
                                        else None, ".2f", " %")),
        ("RMSCD mean / std", lambda c: f"{_fmt(c['registration']['mean_rmscd'], '.2f')} / "
                                       f"{_fmt(c['registration']['variability'], '.2f')}"),
        ("reliability", lambda c: _fmt(c["registration"]["reliability"], ".3f")),
    ]
    head = f"  {'':<24}{'video':>22}" + (f"{'reference':>22}" if ref else "")
    print(head)
    for name, fn in rows:
        line = f"  {name:<24}{fn(v):>22}"
        if ref:
            line += f"{fn(ref):>22}"
        print(line)
    if cmp_:
        print(f"  video vs reference      PSNR {_fmt(cmp_['psnr_mean_db'], '.2f', ' dB')}, "
              f"SSIM {_fmt(cmp_['ssim_mean'], '.4f')}, MSE {_fmt(cmp_['mse_mean'], '.1f')}")
    if b:
        print(f"  bundled paths           cropping {_fmt(b['cropping'])} (area {_fmt(b['cropping_area'])}), "
              f"distortion {_fmt(b['distortion'])}, stability mean {_fmt(b['stability_mean'])} "
              f"min {_fmt(b['stability_min'])}")
    if j:
        print(f"  residual jitter         video {_fmt(j['video_px'], '.3f', ' px')}"
              + (f", reference {_fmt(j['reference_px'], '.3f', ' px')}" if j["reference"] else "")
              + (f" ({_fmt(j['removed_pct'], '.1f', ' %')} removed)" if j["removed_pct"] is not None else ""))
    for f in r["flags"]:
        print(f"  flag: {f}")
    if report:
        print(f"  report                  {report}")


def _cmd_evaluate(args) -> int:
    from .evaluate import evaluate

    if args.max_frames is not None and args.max_frames < 2:
        raise OptionError(f"--max-frames must be at least 2, got {args.max_frames}")
    report_dir = _check_report_dir(args.report) if args.report else None
    progress, close = _progress(args.quiet or args.json)
    try:
        res = evaluate(args.video, args.reference, ideal=args.ideal, max_frames=args.max_frames,
                       trim=args.trim, bundled=not args.no_bundled, progress=progress)
        report = None
        if report_dir is not None:
            from .viz import write_report

            report = write_report(res, report_dir)
            res["report"] = report
    finally:
        close()
    if args.json:
        print(_dumps(res))
    else:
        _print_eval(res, report)
    return 0


# --------------------------------------------------------------------------- parsers

def add_parsers(sub) -> None:
    """Add ``synth`` and ``evaluate`` to the ``steadyframe`` subparsers."""
    from .bench.synth import INTENSITIES, JITTERS, PATHS

    s = sub.add_parser("synth", help="make a shaky clip with known ground truth from a real photograph",
                       description="Write shaky.mp4 (or shaky.mkv with --codec ffv1), the jitter-free "
                                   "ideal.mkv and truth.json (exact per-frame transforms) into OUTDIR.")
    s.add_argument("outdir", metavar="OUTDIR", help="folder to write into (created)")
    s.add_argument("--photo", default="astronaut", metavar="NAME|PATH",
                   help="a photograph shipped with scikit-image (astronaut, coffee, chelsea, rocket, "
                        "camera, brick, grass, gravel, moon, ...) or an image file (default: %(default)s)")
    s.add_argument("--size", default="640x360", metavar="WxH", help="frame size (default: %(default)s)")
    s.add_argument("--frames", type=int, default=150, metavar="N", help="clip length (default: %(default)s)")
    s.add_argument("--fps", type=float, default=30.0, metavar="F", help="frame rate (default: %(default)s)")
    s.add_argument("--path", default="static", choices=PATHS, help="intentional camera motion (default: %(default)s)")
    s.add_argument("--jitter", default="handheld", choices=JITTERS,
                   help="kind of shake: vibration 6-15 Hz, sparse decaying impacts, handheld drift "
                        "(default: %(default)s)")
    s.add_argument("--intensity", default="medium", choices=INTENSITIES,
                   help="shake strength: low < 1 px, medium 1-3 px, high >= 3 px mean inter-frame "
                        "displacement (default: %(default)s)")
    s.add_argument("--low-light", action="store_true", help="darken the scene and lower its contrast")
    s.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                   help="sensor noise sigma in grey levels (default: 0)")
    s.add_argument("--blur", type=float, default=0.0, metavar="K",
                   help="motion blur: kernel length K * shake speed in px (default: 0)")
    s.add_argument("--moving-object", action="store_true", help="add an independently moving patch")
    s.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default: 0)")
    s.add_argument("--codec", default="h264", choices=["h264", "ffv1"],
                   help="codec of the shaky clip; the ideal clip is always ffv1 (default: %(default)s)")
    s.add_argument("--json", action="store_true", help="print the result as one JSON document")
    s.set_defaults(func=_cmd_synth)

    e = sub.add_parser("evaluate", help="measure how steady a video is (and how much steadier than its original)",
                       description="Inter-frame MSE/PSNR/SSIM, ITF, edge density, sharpness (over the "
                                   "picture, border fill excluded), roughness and high-frequency jitter "
                                   "measured on the frames, motion intensity, RMSCD/reliability, border "
                                   "fill; with --reference also "
                                   "stabilized-vs-original curves and the bundled-paths cropping, "
                                   "distortion and stability; with --ideal the residual jitter. "
                                   "Definitions: docs/metrics.md.")
    e.add_argument("video", metavar="VIDEO", help="the video to judge (e.g. the stabilized one)")
    e.add_argument("--reference", metavar="ORIGINAL", help="the original the video was stabilized from")
    e.add_argument("--ideal", metavar="IDEAL", help="a jitter-free clip of the same scene (steadyframe synth's "
                                                    "ideal.mkv): report the residual jitter in px")
    e.add_argument("--max-frames", type=int, metavar="N", help="evaluate only the first N frames")
    e.add_argument("--trim", action="store_true",
                   help="when the inputs differ in length compare the first min(...) frames "
                        "(flagged) instead of failing")
    e.add_argument("--no-bundled", action="store_true",
                   help="skip the (SIFT-based, slow) bundled-paths cropping/distortion/stability")
    e.add_argument("--report", metavar="DIR", help="write DIR/report.html, one self-contained page")
    e.add_argument("--json", action="store_true", help="print the result as one JSON document")
    e.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_evaluate)
