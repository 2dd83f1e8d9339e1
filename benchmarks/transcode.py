"""Stabilizing against the cost of a plain transcode and of vid.stab, at identical encoder settings.

    .venv/bin/python -m benchmarks transcode                 # 640x360 and 1280x720, 300 frames, 2 repeats
    .venv/bin/python -m benchmarks transcode --frames 90 --repeat 1 --sizes 640x360   # smoke run

On synthetic shaken clips (``steadyframe.bench.synth``, handheld medium
shake, cached under ``benchmarks/_work/synth``), in one process and one run,
each repeat times, in an order rotated between repeats:

* ``transcode``: the FFmpeg command-line tool decoding the clip and encoding it
  again (libx264, yuv420p, the crf and preset below, FFmpeg's own threads): the
  floor any stabilizer that writes h264 has to pay;
* ``vid.stab``: FFmpeg's ``vidstabdetect`` pass then its ``vidstabtransform``
  pass with the same encoder settings (shakiness 8, accuracy 15, smoothing 30,
  optimal zoom);
* ``steadyframe``: ``steadyframe.stabilize(src, dst, crf=..., encoder_preset=...)``
  with every other setting at its default (the default border plans a
  clip-wide zoom, so the file is decoded twice: an analysis pass and a render
  pass);
* ``steadyframe border=black``: the same with ``border="black"``, which reads
  the file once.

It prints the median seconds of each, the median (over repeats) of the ratio
of each time to the transcode's and to vid.stab's in the same repeat, and the
residual jitter of each output against the ideal (unshaken) clip
(``steadyframe.bench.jitter.residual_jitter_files``, RMS of the
high-frequency misalignment in pixels).  The machine may be shared: only the
ratios within one repeat are meaningful, the seconds are indicative.
"""

from __future__ import annotations

import json
import multiprocessing
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import _common as C
from . import _peers

DEFAULT_SIZES = ("640x360", "1280x720")


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        size = (0, 0)
    if not sep or min(size) < 64 or size[0] % 2 or size[1] % 2:
        raise ValueError(f"size must look like 640x360 (even, at least 64), got {text!r}")
    return size


def _jitter(args) -> float:
    from steadyframe.bench import residual_jitter_files

    return float(residual_jitter_files(*args).rms_px)


def _ours(src, dst, crf: int, preset: str, **options) -> float:
    import steadyframe

    t0 = time.perf_counter()
    steadyframe.stabilize(str(src), str(dst), crf=crf, encoder_preset=preset, **options)
    return time.perf_counter() - t0


def configs(crf: int, preset: str):
    """(name, run(src, dst) -> seconds) of every contender."""
    return [
        ("transcode", lambda s, d: _peers.run_transcode_ffmpeg(s, d, crf=crf, preset=preset)["seconds"]),
        ("vid.stab", lambda s, d: _peers.run_vidstab_ffmpeg(s, d, crf=crf, preset=preset)["seconds"]),
        ("steadyframe", lambda s, d: _ours(s, d, crf, preset)),
        ("steadyframe border=black", lambda s, d: _ours(s, d, crf, preset, border="black")),
    ]


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--sizes", nargs="+", default=list(DEFAULT_SIZES), help="clip sizes (default 640x360 1280x720)")
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--repeat", type=int, default=2, help="repeats (default 2)")
    ap.add_argument("--crf", type=int, default=12, help="libx264 crf for every contender (default 12)")
    ap.add_argument("--preset", default="veryfast", help="libx264 preset for every contender (default veryfast)")
    C.add_output_args(ap)
    a = ap.parse_args(argv)
    try:
        sizes = [_size(s) for s in a.sizes]
    except ValueError as e:
        ap.error(str(e))
    if a.frames < 30 or a.repeat < 1:
        ap.error("--frames must be at least 30 and --repeat at least 1")
    avail = _peers.peers_available()
    if not (avail["transcode_ffmpeg"] and avail["vidstab_ffmpeg"]):
        print(f"python -m benchmarks transcode: {avail['hint']}", file=sys.stderr)
        return 2
    log = C.Log(a.quiet)
    from steadyframe.bench import SynthSpec

    cmd = C.command(__name__, argv)
    env = C.environment()
    names = [n for n, _ in configs(a.crf, a.preset)]
    raw: dict = {"command": cmd, "environment": env, "crf": a.crf, "preset": a.preset, "clips": {}}
    sections = []
    with tempfile.TemporaryDirectory(prefix="sf-transcode-") as tmpd:
        tmp = Path(tmpd)
        for size in sizes:
            spec = SynthSpec(size=size, n_frames=a.frames, path="pan", jitter="handheld", intensity="medium")
            clip = C.synth_clip(spec, log=log)
            label = f"{size[0]}x{size[1]}"
            times = {n: [] for n in names}
            ratio_t = {n: [] for n in names}
            ratio_v = {n: [] for n in names}
            outs = {}
            runs = configs(a.crf, a.preset)
            for rep in range(a.repeat):
                order = runs[rep % len(runs):] + runs[:rep % len(runs)]
                got = {}
                for name, fn in order:
                    dst = tmp / f"{label}-{name.replace(' ', '_').replace('=', '-')}.mp4"
                    got[name] = fn(clip["shaky"], dst)
                    outs[name] = dst
                    log(f"{label} repeat {rep + 1}: {name} {got[name]:.2f} s")
                for n in names:
                    times[n].append(got[n])
                    ratio_t[n].append(got[n] / got["transcode"])
                    ratio_v[n].append(got[n] / got["vid.stab"])
            jit = {}
            if not a.no_jitter:
                todo = {"input": clip["shaky"], **{n: outs[n] for n in names if n != "transcode"}}
                args = [(str(v), str(clip["ideal"])) for v in todo.values()]
                if a.jobs > 1:
                    with ProcessPoolExecutor(a.jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
                        vals = list(ex.map(_jitter, args))
                else:
                    vals = [_jitter(x) for x in args]
                jit = dict(zip(todo, vals))
                log(f"{label}: jitter {json.dumps({k: round(v, 3) for k, v in jit.items()})}")
            rows = []
            for n in names:
                rows.append([n, C.median(times[n]), C.spread(times[n]), a.frames / C.median(times[n]),
                             C.median(ratio_t[n]), C.median(ratio_v[n]),
                             jit.get(n, jit.get("input") if n == "transcode" else None)])
            sections.append(f"### {label}, {a.frames} frames\n\n" + C.table(
                ["", "seconds (median)", "range", "fps", "x transcode", "x vid.stab", "jitter px"], rows))
            raw["clips"][label] = {"times": times, "ratio_transcode": ratio_t, "ratio_vidstab": ratio_v,
                                   "jitter": jit, "clip": str(clip["shaky"])}
    report = "\n\n".join([
        f"Command: `{cmd}`", env,
        f"Every contender encodes libx264 crf {a.crf}, preset {a.preset}, yuv420p. Seconds are medians of "
        f"{a.repeat} repeats (range min-max); ratios are taken within each repeat, then their median. "
        "The transcode row's jitter is the input's (it is not stabilized).",
        *sections,
    ])
    print(report)
    if a.out:
        Path(a.out).write_text(report + "\n")
        Path(str(a.out) + ".json").write_text(json.dumps(raw, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
