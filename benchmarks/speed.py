"""Speed of steadyframe by stage and end to end, per channel, on a synthetic clip.

    .venv/bin/python -m benchmarks speed            # 640x480, 300 frames, handheld medium, 3 repeats
    .venv/bin/python -m benchmarks speed --quick    # 60 frames, 1 repeat (smoke run)

Prints Markdown tables to stdout (progress goes to stderr):

1. Milliseconds per frame by stage for each channel (klt, orb, sift, akaze),
   measured by running the stages one after another with the library's own
   functions on the same h264 input: decode (``steadyframe.io.open_source``,
   I420 planes as ``stabilize`` decodes them),
   analysis prepare / features / fit / fallback (``MotionAnalyzer``'s
   per-frame ``timings_ms``), analysis overhead (analysis wall time not in
   those), smoothing + planning (the path planner), warp (``steadyframe.warp``,
   planes as ``stabilize`` warps them) and encode (``steadyframe.io.VideoSink``,
   h264, the default crf/preset).  The stages run unthreaded here, so their sum is
   the serial cost; ``stabilize`` overlaps decode and encode in threads.
2. End-to-end fps of ``steadyframe.api.stabilize`` (h264 in, h264 out, default
   settings apart from the channel), its ratio to a plain transcode through
   steadyframe.io (same encoder settings, same decode/encode threading) timed
   in the same repeat, and residual jitter against the ideal clip.
3. Baselines: the steadyframe.io transcode and ffmpeg's plain transcode
   (libx264, same crf/preset).
4. Analysis-scale sweep for the default channel: analysis width 320 / 480 /
   640 (``analysis_width=``): fps and residual jitter.

Timings on a shared machine are noisy: every repeat runs every configuration
once, in an order rotated between repeats, and the tables give medians (with
the min-max range of end-to-end fps).  Ratios are taken within a repeat, then
the median of the ratios is reported.

Writes only to a temporary folder and the clip cache ``benchmarks/_work/synth``
(``--out FILE`` also saves the report and ``FILE.json`` the raw numbers).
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
from . import _engine
from . import _peers

CHANNELS = ("klt", "orb", "sift", "akaze")
STAGES = ("decode", "prepare", "features", "fit", "fallback", "analysis other", "smooth+plan", "warp", "encode")


def _jitter(args):
    out, ideal = args
    from steadyframe.bench import residual_jitter_files

    r = residual_jitter_files(out, ideal)
    return float(r.rms_px), int(r.info["n_stabilized"]), int(r.info["n_ideal"])


def run_stages(src: str, cfg, tmp: Path) -> dict:
    """One pass of every stage, serially; seconds per stage and the frame count."""
    import numpy as np

    from steadyframe.io import VideoSink, open_source

    t = {}
    t0 = time.perf_counter()
    with open_source(src) as source:
        frames = list(source.frames(planes=True))  # as stabilize() decodes
        size, fps, tb = (source.width, source.height), source.fps, source.time_base
    t["decode"] = time.perf_counter() - t0
    n = len(frames)

    t0 = time.perf_counter()
    reports = _engine.analyze(frames, cfg, size)
    analysis = time.perf_counter() - t0
    for k in ("prepare", "features", "fit", "fallback"):
        t[k] = sum(r.timings_ms.get(k, 0.0) for r in reports) / 1e3
    t["analysis other"] = max(0.0, analysis - sum(t[k] for k in ("prepare", "features", "fit", "fallback")))

    t0 = time.perf_counter()
    motions = np.stack([r.motion for r in reports[1:]])
    plan = _engine.plan(motions, size, cfg)
    t["smooth+plan"] = time.perf_counter() - t0

    dst = tmp / "stages.mp4"
    with VideoSink(dst, width=size[0], height=size[1], fps=fps, time_base=tb, codec=cfg.render.codec,
                   crf=cfg.render.crf, preset=cfg.render.preset) as sink:
        t0 = time.perf_counter()
        last = len(plan.correction) - 1
        warped = [_engine.warp(fr, plan.correction[min(i, last)], cfg.render.border, planes=sink.takes_i420)
                  for i, fr in enumerate(frames)]
        t["warp"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        for fr, (img, is_planes) in zip(frames, warped):
            (sink.write_i420 if is_planes else sink.write)(img, pts=fr.pts)
        t["encode"] = time.perf_counter() - t0
    fell_back = sum(1 for r in reports if r.fell_back)
    return {"seconds": t, "frames": n, "fell_back": fell_back}


def run_e2e(src: str, dst: Path, options: dict) -> dict:
    from steadyframe.api import stabilize

    t0 = time.perf_counter()
    r = stabilize(src, dst, **options)
    secs = time.perf_counter() - t0
    return {"seconds": secs, "frames": r.summary["frames"], "frames_out": r.summary["frames_out"],
            "fps": r.summary["frames_out"] / secs, "fell_back": r.summary["fell_back"]}


def run_transcode_sf(src: str, dst: Path, cfg) -> dict:
    """Decode + encode through steadyframe.io, threaded as ``stabilize``'s pass 2 is."""
    from steadyframe._threads import BackgroundWriter, prefetch
    from steadyframe.io import VideoSink, open_source

    t0 = time.perf_counter()
    n = 0
    with open_source(src) as source, VideoSink(
            dst, width=source.width, height=source.height, fps=source.fps, time_base=source.time_base,
            codec=cfg.render.codec, crf=cfg.render.crf, preset=cfg.render.preset) as sink:
        def write(fr):
            if fr.yuv is not None and sink.takes_i420:
                sink.write_i420(fr.yuv, pts=fr.pts)
            else:
                sink.write(fr.image, pts=fr.pts)

        writer = BackgroundWriter(write, depth=6)
        try:
            for fr in prefetch(source.frames(planes=True)):
                writer.submit(fr)
                n += 1
        finally:
            writer.close()
    secs = time.perf_counter() - t0
    return {"seconds": secs, "frames": n, "fps": n / secs}


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--quick", action="store_true", help="smoke run: 60 frames, 1 repeat")
    ap.add_argument("--frames", type=int, default=300, help="clip length (default 300)")
    ap.add_argument("--size", default="640x480", help="WxH of the synthetic clip (default 640x480)")
    ap.add_argument("--jitter", default="handheld", help="synthetic shake: vibration, impacts, handheld (default)")
    ap.add_argument("--intensity", default="medium", help="low, medium (default), high")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--repeat", type=int, default=3, help="repeats of every configuration (default 3)")
    ap.add_argument("--channels", default=",".join(CHANNELS), help="comma list (default klt,orb,sift,akaze)")
    ap.add_argument("--widths", default="320,480,640", help="analysis widths of the sweep (default 320,480,640)")
    ap.add_argument("--no-ffmpeg", action="store_true", help="skip ffmpeg's transcode baseline")
    C.add_output_args(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.frames, a.repeat = min(a.frames, 60), 1
    log = C.Log(a.quiet)

    from steadyframe.bench import SynthSpec
    from steadyframe.config import build_config

    w, h = (int(x) for x in a.size.lower().split("x"))
    spec = SynthSpec(size=(w, h), n_frames=a.frames, jitter=a.jitter, intensity=a.intensity,
                     path="static", seed=a.seed)
    clip = C.synth_clip(spec, log=log)
    src, ideal = str(clip["shaky"]), str(clip["ideal"])
    channels = [c.strip() for c in a.channels.split(",") if c.strip()]
    widths = [int(x) for x in a.widths.split(",") if x.strip()]
    base_cfg = build_config()
    default_channel = base_cfg.channel.name
    load_start = C.loadavg()

    ff_ok = not a.no_ffmpeg and _peers.peers_available()["transcode_ffmpeg"]

    res = {"stages": {c: [] for c in channels}, "e2e": {c: [] for c in channels},
           "sweep": {wd: [] for wd in widths}, "tc_sf": [], "tc_ff": [], "ratio": {c: [] for c in channels},
           "sweep_ratio": {wd: [] for wd in widths}}
    outputs = {}
    tmpdir = tempfile.TemporaryDirectory(prefix="sf_speed_")
    tmp = Path(tmpdir.name)
    try:
        for rep in range(a.repeat):
            jobs = [("tc_sf", None), ("tc_ff", None)] if ff_ok else [("tc_sf", None)]
            jobs += [("stages", c) for c in channels] + [("e2e", c) for c in channels]
            jobs += [("sweep", wd) for wd in widths]
            k = rep % len(jobs)
            jobs = jobs[k:] + jobs[:k]  # rotate the order between repeats
            rep_res = {}
            for kind, arg in jobs:
                log(f"repeat {rep + 1}/{a.repeat}: {kind} {arg or ''}")
                if kind == "tc_sf":
                    r = run_transcode_sf(src, tmp / "tc_sf.mp4", base_cfg)
                elif kind == "tc_ff":
                    r = _peers.run_transcode_ffmpeg(src, tmp / "tc_ff.mp4", crf=base_cfg.render.crf,
                                                    preset=base_cfg.render.preset)
                    outputs["tc_ff"] = tmp / "tc_ff.mp4"
                elif kind == "stages":
                    r = run_stages(src, build_config(channel=arg), tmp)
                elif kind == "e2e":
                    dst = tmp / f"e2e_{arg}.mp4"
                    r = run_e2e(src, dst, {"channel": arg})
                    outputs[("e2e", arg)] = dst
                else:
                    dst = tmp / f"sweep_{arg}.mp4"
                    r = run_e2e(src, dst, {"analysis_width": arg})
                    outputs[("sweep", arg)] = dst
                rep_res[(kind, arg)] = r
                (res[kind] if arg is None else res[kind][arg]).append(r)
            tc = rep_res[("tc_sf", None)]["fps"]
            for c in channels:
                res["ratio"][c].append(rep_res[("e2e", c)]["fps"] / tc)
            for wd in widths:
                res["sweep_ratio"][wd].append(rep_res[("sweep", wd)]["fps"] / tc)

        jit = {}
        if not a.no_jitter:
            todo = [("input", src)] + [(k, str(p)) for k, p in outputs.items() if k != "tc_ff"]
            log(f"residual jitter of {len(todo)} clips ({a.jobs} processes)")
            # spawn, not fork: forking after OpenCV/PyAV threads ran can deadlock the workers
            with ProcessPoolExecutor(max_workers=max(1, a.jobs), mp_context=multiprocessing.get_context("spawn")) as ex:
                for (k, _), v in zip(todo, ex.map(_jitter, [(p, ideal) for _, p in todo])):
                    jit[k] = v
                    log(f"jitter {len(jit)}/{len(todo)}: {k}: {v[0]:.3f} px")
    finally:
        tmpdir.cleanup()
    load_end = C.loadavg()

    # ------------------------------------------------------------ report
    n = a.frames
    out = []
    out.append(f"## steadyframe speed: {w}x{h}, {n} frames, {a.jitter} {a.intensity} (seed {a.seed}), h264 in / h264 out\n")
    out.append(C.environment())
    out.append(f"Load average at start of timing: {load_start}; at end: {load_end}. "
               f"{a.repeat} repeat(s), medians shown. Encoder: {base_cfg.render.codec} crf {base_cfg.render.crf} "
               f"preset {base_cfg.render.preset}. Default channel: {default_channel}; default analysis width "
               f"{base_cfg.analysis.target_width}.\n")
    out.append(f"Command: `{C.command(__name__, argv)}`\n")

    out.append("### Milliseconds per frame by stage (serial, median of repeats)\n")
    hdr = ["channel"] + list(STAGES) + ["sum", "fps (serial)"]
    rows = []
    for c in channels:
        st = res["stages"][c]
        ms = {s: C.median(r["seconds"][s] / r["frames"] * 1e3 for r in st) for s in STAGES}
        total = sum(ms.values())
        rows.append([c] + [ms[s] for s in STAGES] + [total, 1e3 / total])
    out.append(C.table(hdr, rows))
    out.append("\n`fallback` is the time spent in the fallback chain (direct alignment ...) on frames "
               "whose fit failed; `analysis other` is analysis wall time outside the timed parts "
               "(report bookkeeping).\n")

    out.append("### End to end: `steadyframe.api.stabilize(src, dst, channel=...)`\n")
    tc_fps = C.median(r["fps"] for r in res["tc_sf"])
    rows = []
    for c in channels:
        e = res["e2e"][c]
        fps = [r["fps"] for r in e]
        j = jit.get(("e2e", c))
        rows.append([c + (" (default)" if c == default_channel else ""), C.median(fps), C.spread(fps),
                     C.median(1e3 / f for f in fps), C.median(res["ratio"][c]),
                     f"{e[-1]['frames_out']}/{e[-1]['frames']}", e[-1]["fell_back"],
                     f"{j[0]:.3f}" if j else None])
    out.append(C.table(["channel", "fps", "fps range", "ms/frame", "fps / sf transcode fps",
                        "frames out/in", "fell back", "residual jitter px"], rows))
    if "input" in jit:
        out.append(f"\nResidual jitter of the unstabilized input: {jit['input'][0]:.3f} px "
                   "(`bench.jitter.residual_jitter_files`, defaults: cutoff 15 frames, homography, max_side 480).\n")

    out.append("### Baselines: plain transcode (decode + encode, same encoder settings)\n")
    rows = []
    f = [r["fps"] for r in res["tc_sf"]]
    rows.append(["steadyframe.io (prefetch + background writer)", C.median(f), C.spread(f), C.median(1e3 / x for x in f)])
    if ff_ok:
        f = [r["fps"] for r in res["tc_ff"]]
        rows.append([f"ffmpeg -c:v libx264 -crf {base_cfg.render.crf} -preset {base_cfg.render.preset} (subprocess wall)",
                     C.median(f), C.spread(f), C.median(1e3 / x for x in f)])
    else:
        rows.append(["ffmpeg transcode", "not run (ffmpeg/libx264 missing or --no-ffmpeg)", "", ""])
    out.append(C.table(["transcode", "fps", "fps range", "ms/frame"], rows))

    out.append(f"\n### Analysis-scale sweep, default channel ({default_channel})\n")
    rows = []
    for wd in widths:
        e = res["sweep"][wd]
        fps = [r["fps"] for r in e]
        j = jit.get(("sweep", wd))
        rows.append([wd if wd < w else f"{wd} (full frame)" if wd == w else f"{wd} (capped at {w})",
                     "yes" if wd == base_cfg.analysis.target_width else "", C.median(fps), C.spread(fps),
                     C.median(res["sweep_ratio"][wd]), e[-1]["fell_back"], f"{j[0]:.3f}" if j else None])
    out.append(C.table(["analysis width", "default", "fps", "fps range", "fps / sf transcode fps",
                        "fell back", "residual jitter px"], rows))
    report = "\n".join(out) + "\n"
    print(report)
    if a.out:
        Path(a.out).write_text(report)
        raw = {"args": vars(a), "load_start": load_start, "load_end": load_end,
               "stages": res["stages"], "e2e": res["e2e"], "tc_sf": res["tc_sf"], "tc_ff": res["tc_ff"],
               "sweep": {str(k): v for k, v in res["sweep"].items()},
               "jitter": {("/".join(map(str, k)) if isinstance(k, tuple) else k): v for k, v in jit.items()}}
        Path(str(a.out) + ".json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
