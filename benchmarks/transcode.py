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
  the file once;
* ``steadyframe NAME`` for each ``--variant NAME=opt=val,...``: the default
  with those options.

It prints the median seconds of each, the median (over repeats) of the ratio
of each time to the transcode's and to vid.stab's in the same repeat, and the
residual jitter of each output against the ideal (unshaken) clip
(``steadyframe.bench.jitter.residual_jitter_files``, RMS of the
high-frequency misalignment in pixels).  The machine may be shared: only the
ratios within one repeat are meaningful, the seconds are indicative.

Two other tables, each instead of the comparison, on the first size:

* ``--codec-threads``: ``stabilize(..., border="black")`` with the decoder's and
  the encoder's thread counts left to FFmpeg/libx264 (the default) or fixed
  (``steadyframe.io._sources.DECODER_THREADS``, ``_writer.ENCODER_THREADS``):
  wall and CPU seconds (``getrusage``) and their ratios to the automatic
  setting within each repeat.
* ``--analysis-cost``: ``MotionAnalyzer.analyze`` alone over the decoded luma
  planes (no decoding or encoding timed), for analysis widths and point
  budgets: ms per frame and the ratio to the default within each repeat.
* ``--cpu-budget``: CPU seconds (``getrusage``, this process and its children)
  of the transcode, of ``stabilize(..., border="black")`` and of the default,
  the cores they keep busy and the size of what they write; then each stage of
  the default path on its own (decode, analysis-frame preparation, features
  and fit, the warp, and the encoder given the decoded planes as they are or
  shifted by a sub-pixel amount): where a two-core machine's time goes.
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


def configs(crf: int, preset: str, variants=()):
    """(name, run(src, dst) -> seconds) of every contender; ``variants``: more
    (name, options) runs of steadyframe."""
    extra = [(f"steadyframe {name}", lambda s, d, o=opts: _ours(s, d, crf, preset, **o)) for name, opts in variants]
    return [
        ("transcode", lambda s, d: _peers.run_transcode_ffmpeg(s, d, crf=crf, preset=preset)["seconds"]),
        ("vid.stab", lambda s, d: _peers.run_vidstab_ffmpeg(s, d, crf=crf, preset=preset)["seconds"]),
        ("steadyframe", lambda s, d: _ours(s, d, crf, preset)),
        ("steadyframe border=black", lambda s, d: _ours(s, d, crf, preset, border="black")),
    ] + extra


THREAD_SETTINGS = (("automatic / automatic", 0, 0), ("2 / automatic", 2, 0), ("automatic / 2", 0, 2),
                   ("2 / 2", 2, 2))

ANALYSIS_SETTINGS = (("default", {}), ("analysis_width=320", {"analysis_width": 320}),
                     ("max_keypoints=300", {"max_keypoints": 300}), ("max_keypoints=150", {"max_keypoints": 150}),
                     ("analysis_width=320, max_keypoints=300", {"analysis_width": 320, "max_keypoints": 300}))


def _rotated(items, rep):
    items = list(items)
    k = rep % len(items)
    return items[k:] + items[:k]


def codec_threads(src, a, tmp: Path, log) -> str:
    """The codec-threading table (see the module's docstring)."""
    import steadyframe.io._sources as sources
    import steadyframe.io._writer as writer

    wall = {n: [] for n, *_ in THREAD_SETTINGS}
    cpu = {n: [] for n, *_ in THREAD_SETTINGS}
    keep = sources.DECODER_THREADS, writer.ENCODER_THREADS
    try:
        _ours(src, tmp / "warm.mp4", a.crf, a.preset, border="black")
        for rep in range(a.repeat):
            for name, dec, enc in _rotated(THREAD_SETTINGS, rep):
                sources.DECODER_THREADS, writer.ENCODER_THREADS = dec, enc
                c0 = _cpu_seconds()
                wall[name].append(_ours(src, tmp / "threads.mp4", a.crf, a.preset, border="black"))
                cpu[name].append(_cpu_seconds() - c0)
                log(f"threads {name}: {wall[name][-1]:.2f} s")
    finally:
        sources.DECODER_THREADS, writer.ENCODER_THREADS = keep
    ref = THREAD_SETTINGS[0][0]
    rows = [[n, C.median(wall[n]), C.median([x / y for x, y in zip(wall[n], wall[ref])]),
             C.median(cpu[n]), C.median([x / y for x, y in zip(cpu[n], cpu[ref])])] for n, *_ in THREAD_SETTINGS]
    return C.table(["decoder / encoder threads", "wall s", "x automatic", "CPU s", "x automatic"], rows, 3)


def analysis_cost(src, a, log) -> str:
    """The analysis-cost table (see the module's docstring)."""
    from steadyframe.analysis import MotionAnalyzer
    from steadyframe.config import build_config
    from steadyframe.io import open_source

    with open_source(str(src)) as source:
        lumas = [f.luma.copy() for f in source.frames(planes=True)]
    h, w = lumas[0].shape
    ms = {n: [] for n, _ in ANALYSIS_SETTINGS}
    for rep in range(a.repeat):
        for name, opts in _rotated(ANALYSIS_SETTINGS, rep):
            an = MotionAnalyzer(build_config(**opts), w, h)
            t0 = time.perf_counter()
            for n, g in enumerate(lumas):
                an.analyze(g, n, n / 30.0)
            ms[name].append(1e3 * (time.perf_counter() - t0) / len(lumas))
            log(f"analysis {name}: {ms[name][-1]:.2f} ms/frame")
    ref = ANALYSIS_SETTINGS[0][0]
    rows = [[n, C.median(ms[n]), C.median([x / y for x, y in zip(ms[n], ms[ref])]), C.spread(ms[n])]
            for n, _ in ANALYSIS_SETTINGS]
    return C.table(["analysis", "ms/frame", "x default", "range"], rows)


def _cpu_seconds() -> float:
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def cpu_budget(src, a, tmp: Path, log) -> str:
    """The CPU-budget tables (see the module's docstring)."""
    import numpy as np

    from steadyframe.analysis import MotionAnalyzer
    from steadyframe.config import build_config
    from steadyframe.io import VideoSink, open_source, probe
    from steadyframe.render import Renderer, make_border

    runs = [("transcode", lambda d: _peers.run_transcode_ffmpeg(src, d, crf=a.crf, preset=a.preset)),
            ("steadyframe border=black", lambda d: _ours(src, d, a.crf, a.preset, border="black")),
            ("steadyframe", lambda d: _ours(src, d, a.crf, a.preset))]
    wall = {n: [] for n, _ in runs}
    cpu = {n: [] for n, _ in runs}
    size_mb = {}
    for rep in range(a.repeat):
        for name, run in _rotated(runs, rep):
            dst = tmp / f"budget-{len(wall[name])}.mp4"
            c0, t0 = _cpu_seconds(), time.perf_counter()
            run(dst)
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(_cpu_seconds() - c0)
            size_mb[name] = dst.stat().st_size / 1e6
            log(f"budget {name}: {wall[name][-1]:.2f} s wall, {cpu[name][-1]:.2f} s CPU")
    n = probe(str(src)).frame_count or a.frames
    ref = runs[0][0]
    rows = [[name, C.median(wall[name]), C.median(cpu[name]), C.median(cpu[name]) / C.median(wall[name]),
             1e3 * C.median(cpu[name]) / n, C.median([x / y for x, y in zip(cpu[name], cpu[ref])]), size_mb[name]]
            for name, _ in runs]
    whole = C.table(["run", "wall s", "CPU s", "cores busy", "CPU ms/frame", "CPU x transcode", "output MB"], rows, 3)
    # each stage on its own, in this process (CPU time, with OpenCV's own threads as the run has them)
    cfg = build_config()
    source = open_source(str(src))
    w, h, tb = source.width, source.height, source.time_base
    stages = []

    def stage(name, fn):
        c0, t0 = _cpu_seconds(), time.perf_counter()
        out = fn()
        stages.append([name, 1e3 * (_cpu_seconds() - c0) / n, 1e3 * (time.perf_counter() - t0) / n])
        return out

    frames = stage("decode (I420 planes)", lambda: list(source.frames(planes=True)))
    source.close()
    analyzer = MotionAnalyzer(cfg, w, h)
    grays = stage("prepare the analysis frame", lambda: [analyzer.prepare(f.luma) for f in frames])
    stage("features and fit", lambda: [analyzer.analyze(None, i, f.time, gray=g)
                                       for i, (f, g) in enumerate(zip(frames, grays))])
    renderer = Renderer(make_border("black", (w, h)), interpolation=cfg.render.interpolation)
    shift = np.array([[1.0, 0.0, 3.3], [0.0, 1.0, -2.1], [0.0, 0.0, 1.0]])
    warped = stage(f"warp ({cfg.render.interpolation}, a sub-pixel shift)",
                   lambda: [renderer.render(f, shift, planes=True)[0] for f in frames])

    def encode(planes, dst):
        with VideoSink(dst, width=w, height=h, fps=30, time_base=tb, codec="h264", crf=a.crf,
                       preset=a.preset) as sink:
            for f, p in zip(frames, planes):
                sink.write_i420(p, pts=f.pts)

    stage("encode the decoded planes as they are", lambda: encode([f.yuv for f in frames], tmp / "same.mp4"))
    stage("encode the shifted planes", lambda: encode(warped, tmp / "shifted.mp4"))
    parts = C.table(["stage", "CPU ms/frame", "wall ms/frame"], stages, 2)
    return whole + "\n\nEach stage on its own:\n\n" + parts


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--sizes", nargs="+", default=list(DEFAULT_SIZES), help="clip sizes (default 640x360 1280x720)")
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--repeat", type=int, default=2, help="repeats (default 2)")
    ap.add_argument("--crf", type=int, default=12, help="libx264 crf for every contender (default 12)")
    ap.add_argument("--preset", default="veryfast", help="libx264 preset for every contender (default veryfast)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=OPT=VAL[,OPT=VAL]",
                    help="also time steadyframe with these options (repeatable), e.g. w320=analysis_width=320")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--codec-threads", action="store_true", help="only the codec-threading table")
    mode.add_argument("--analysis-cost", action="store_true", help="only the analysis-cost table")
    mode.add_argument("--cpu-budget", action="store_true",
                      help="only the CPU-budget tables: CPU time of the transcode and of steadyframe, by stage")
    C.add_output_args(ap)
    a = ap.parse_args(argv)
    try:
        sizes = [_size(s) for s in a.sizes]
    except ValueError as e:
        ap.error(str(e))
    if a.frames < 30 or a.repeat < 1:
        ap.error("--frames must be at least 30 and --repeat at least 1")
    if a.codec_threads or a.analysis_cost or a.cpu_budget:
        from steadyframe.bench import SynthSpec

        log = C.Log(a.quiet)
        size = sizes[0]
        spec = SynthSpec(size=size, n_frames=a.frames, path="pan", jitter="handheld", intensity="medium")
        clip = C.synth_clip(spec, log=log)
        with tempfile.TemporaryDirectory(prefix="sf-transcode-") as tmpd:
            if a.codec_threads:
                body = codec_threads(clip["shaky"], a, Path(tmpd), log)
            elif a.cpu_budget:
                body = cpu_budget(clip["shaky"], a, Path(tmpd), log)
            else:
                body = analysis_cost(clip["shaky"], a, log)
        report = "\n\n".join([f"Command: `{C.command(__name__, argv)}`", C.environment(),
                               f"### {size[0]}x{size[1]}, {a.frames} frames, {a.repeat} repeats", body])
        print(report)
        if a.out:
            Path(a.out).write_text(report + "\n")
        return 0
    avail = _peers.peers_available()
    if not (avail["transcode_ffmpeg"] and avail["vidstab_ffmpeg"]):
        print(f"python -m benchmarks transcode: {avail['hint']}", file=sys.stderr)
        return 2
    log = C.Log(a.quiet)
    from steadyframe.bench import SynthSpec

    cmd = C.command(__name__, argv)
    env = C.environment()
    try:
        variants = [C.parse_variant(v) for v in a.variant]
    except ValueError as e:
        ap.error(str(e))
    names = [n for n, _ in configs(a.crf, a.preset, variants)]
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
            runs = configs(a.crf, a.preset, variants)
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
