"""steadyframe side by side with python vidstab and FFmpeg's vid.stab on synthetic clips.

    .venv/bin/python -m benchmarks peers                 # 6 clips x 300 frames, 2 repeats
    .venv/bin/python -m benchmarks peers --quick         # 2 clips x 60 frames, 1 repeat
    .venv/bin/python -m benchmarks peers --variant orb=channel=orb --variant crop=border=crop

Install the peers first: ``bash benchmarks/setup_peers.sh``.

Clips: 640x360, 300 frames at 30 fps, scene ``astronaut`` (``--photo``; ``--blur``
adds motion blur along the shake), camera path
``static`` (``--path``), shake vibration / impacts / handheld at medium and
high intensity, fixed seeds; input h264 (libx264 crf 18, preset medium, as
``steadyframe.bench.write_clip`` writes it), ideal clip lossless.

Stabilizers, each run as one subprocess whose wall time is "the command":

* ``steadyframe``: ``steadyframe.api.stabilize(src, dst)`` with default
  settings (h264 crf 20, preset veryfast) in a fresh interpreter; variants
  (``--variant name=opt=val,...``, steadyframe flat options) likewise.
* ``vid.stab s8a15 sm30``: ffmpeg ``vidstabdetect=shakiness=8:accuracy=15``
  then ``vidstabtransform=smoothing=30:optzoom=1``, libx264 crf 20 veryfast.
* ``vid.stab defaults``: ffmpeg ``vidstabdetect`` / ``vidstabtransform`` at
  vid.stab's defaults (shakiness 5, accuracy 15, smoothing 10, optzoom 1),
  libx264 crf 20 veryfast.
* ``python vidstab``: PyPI vidstab 1.7.4 (its own venv, OpenCV 4) with its
  defaults, ``VidStab(kp_method="GFTT").stabilize(smoothing_window=30,
  border_type="black")``.  It writes with OpenCV's VideoWriter, which cannot
  write h264 here: output is **MJPG in .avi** (its default; no crf/preset),
  and it drops the last input frame (N-1 frames out).
* ``no stabilization``: a plain ffmpeg transcode, libx264 crf 20 veryfast
  (the I/O floor, and the jitter of the shaky input).

Measured for each: residual jitter (px) against the ideal clip with
``steadyframe.bench.jitter.residual_jitter_files`` at its defaults for every
output (cutoff 15 frames, homography, max_side 480; the first
min(N_out, N_ideal) frames are compared); fps of the command
(frames out / wall seconds of the whole subprocess, interpreter start and
imports included); fps of the core call where it is known (steadyframe's
``stabilize()`` alone; python vidstab's ``VidStab.stabilize()`` alone); and
whether frames out == frames in (ffprobe packet counts).

Timing on a shared machine: each repeat runs every stabilizer on every clip,
the order rotated between repeats and clips; jitter is measured afterwards
(outputs of the last repeat), in ``--jobs`` processes, so it does not disturb
the timings.  fps are medians; fps ratios are medians of ratios taken within
the same repeat and clip.

Writes to a temporary folder and the clip cache ``benchmarks/_work/synth``;
``--out FILE`` also saves the report (and ``FILE.json``, the raw numbers).
"""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import _common as C
from . import _peers

CLIPS = [(j, i) for j in ("vibration", "impacts", "handheld") for i in ("medium", "high")]
QUICK_CLIPS = [("vibration", "medium"), ("handheld", "high")]

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from steadyframe.api import stabilize
t1 = time.perf_counter()
r = stabilize(sys.argv[1], sys.argv[2], **json.loads(sys.argv[3]))
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "stabilize_s": t2 - t1, "frames_out": r.summary["frames_out"],
                  "fell_back": r.summary["fell_back"]}))
"""


def run_steadyframe(src, dst, options: dict) -> dict:
    cmd = [sys.executable, "-c", _CHILD, str(src), str(dst), json.dumps(options)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    secs = time.perf_counter() - t0
    if p.returncode != 0:
        tail = "\n".join(p.stderr.strip().splitlines()[-10:])
        raise _peers.PeerError(f"steadyframe failed (rc={p.returncode}) on {src} with {options}:\n{tail}")
    info = json.loads(p.stdout.strip().splitlines()[-1])
    out = {"seconds": secs, **info}
    out["frames"] = _peers.count_frames(dst)
    out["input_frames"] = _peers.count_frames(src)
    out["fps"] = out["frames"] / secs
    return out


def _jitter(args):
    out, ideal = args
    from steadyframe.bench import residual_jitter_files

    r = residual_jitter_files(out, ideal)
    return float(r.rms_px), int(r.info["n_stabilized"]), int(r.info["n_ideal"])


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--quick", action="store_true", help="smoke run: 2 clips x 60 frames, 1 repeat")
    ap.add_argument("--frames", type=int, default=300, help="frames per clip (default 300)")
    ap.add_argument("--size", default="640x360", help="WxH (default 640x360)")
    ap.add_argument("--path", default="static", help="intentional camera path: static (default), pan, zoom, rotate")
    ap.add_argument("--clips", default=None,
                    help="comma list of jitter-intensity, e.g. vibration-high,handheld-medium "
                         "(default: vibration, impacts, handheld x medium, high)")
    ap.add_argument("--photo", default="astronaut",
                    help="photograph the clips are cut from (default astronaut; brick repeats its texture)")
    ap.add_argument("--blur", type=float, default=0.0,
                    help="motion blur along the shake, in exposures of a frame (default 0; 0.5 = half a frame)")
    ap.add_argument("--seed", type=int, default=100, help="seed of the first clip; clip k uses seed+k (default 100)")
    ap.add_argument("--repeat", type=int, default=2, help="timing repeats (default 2)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=OPT=VAL[,OPT=VAL]",
                    help="also run steadyframe with these flat options (repeatable)")
    ap.add_argument("--no-python-vidstab", action="store_true", help="skip python vidstab")
    C.add_output_args(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.frames, a.repeat = min(a.frames, 60), 1
    log = C.Log(a.quiet)

    from steadyframe.bench import SynthSpec
    from steadyframe.config import build_config

    cfg = build_config()
    crf, preset = cfg.render.crf, cfg.render.preset
    w, h = (int(x) for x in a.size.lower().split("x"))
    if a.clips:
        pairs = [tuple(c.strip().split("-")) for c in a.clips.split(",") if c.strip()]
    else:
        pairs = QUICK_CLIPS if a.quick else CLIPS

    avail = _peers.peers_available()
    notes = []
    methods = [("steadyframe", "sf", {})]
    for v in a.variant:
        name, opts = C.parse_variant(v)
        build_config(**opts)  # fail early on a bad option
        methods.append((f"steadyframe [{name}: {', '.join(f'{k}={v}' for k, v in opts.items())}]", "sf", opts))
    if avail["vidstab_ffmpeg"]:
        methods.append(("vid.stab s8a15 sm30 (ffmpeg)", "vsff", {"defaults": False}))
        methods.append(("vid.stab defaults (ffmpeg)", "vsff", {"defaults": True}))
    else:
        notes.append("vid.stab (ffmpeg) is MISSING here: not run. " + avail["hint"])
    if a.no_python_vidstab:
        notes.append("python vidstab skipped (--no-python-vidstab).")
    elif avail["vidstab_python"]:
        methods.append(("python vidstab (GFTT, sw30; MJPG .avi)", "vspy", {}))
    else:
        notes.append("python vidstab is MISSING here: not run. " + avail["hint"])
    if avail["transcode_ffmpeg"]:
        methods.append(("no stabilization (ffmpeg transcode)", "tc", {}))
    else:
        notes.append("ffmpeg transcode is MISSING here: not run.")
    for n in notes:
        log(n)

    clips = []
    for k, (jit, inten) in enumerate(pairs):
        spec = SynthSpec(photo=a.photo, size=(w, h), n_frames=a.frames, path=a.path, jitter=jit, intensity=inten,
                         blur=a.blur, seed=a.seed + k)
        p = C.synth_clip(spec, log=log)
        clips.append({"name": f"{jit} {inten}", "seed": spec.seed, "src": str(p["shaky"]), "ideal": str(p["ideal"])})

    load_start = C.loadavg()
    runs = {}  # (clip index, method index) -> list of run dicts
    outputs = {}
    failures = []
    tmpdir = tempfile.TemporaryDirectory(prefix="sf_peers_")
    tmp = Path(tmpdir.name)
    try:
        for rep in range(a.repeat):
            for ci, clip in enumerate(clips):
                order = list(range(len(methods)))
                k = (rep + ci) % len(order)
                order = order[k:] + order[:k]
                for mi in order:
                    label, kind, opts = methods[mi]
                    ext = "avi" if kind == "vspy" else "mp4"
                    dst = tmp / f"c{ci}_m{mi}.{ext}"
                    log(f"repeat {rep + 1}/{a.repeat} clip {clip['name']}: {label}")
                    try:
                        if kind == "sf":
                            r = run_steadyframe(clip["src"], dst, opts)
                            r["core_s"] = r["stabilize_s"]
                        elif kind == "vsff":
                            r = _peers.run_vidstab_ffmpeg(clip["src"], dst, crf=crf, preset=preset, **opts)
                            r["core_s"] = r["seconds"]
                        elif kind == "vspy":
                            r = _peers.run_vidstab_python(clip["src"], dst)
                            r["core_s"] = r["stabilize_s"]
                        else:
                            r = _peers.run_transcode_ffmpeg(clip["src"], dst, crf=crf, preset=preset)
                            r["core_s"] = r["seconds"]
                    except _peers.PeerError as e:
                        failures.append(f"{label} on {clip['name']} (repeat {rep + 1}): {str(e).splitlines()[0]}")
                        log(f"FAILED: {e}")
                        continue
                    r["fps"] = r["frames"] / r["seconds"]
                    r["core_fps"] = r["frames"] / r["core_s"]
                    runs.setdefault((ci, mi), []).append((rep, r))
                    outputs[(ci, mi)] = dst
        load_mid = C.loadavg()
        jit = {}
        if not a.no_jitter and outputs:
            todo = sorted(outputs)
            log(f"residual jitter of {len(todo)} outputs ({a.jobs} processes)")
            # spawn, not fork: forking after OpenCV/PyAV threads ran can deadlock the workers
            with ProcessPoolExecutor(max_workers=max(1, a.jobs), mp_context=multiprocessing.get_context("spawn")) as ex:
                for key, v in zip(todo, ex.map(_jitter, [(str(outputs[k]), clips[k[0]]["ideal"]) for k in todo])):
                    jit[key] = v
                    log(f"jitter {len(jit)}/{len(todo)}: {clips[key[0]]['name']} / {methods[key[1]][0]}: {v[0]:.3f} px")
    finally:
        tmpdir.cleanup()

    # ------------------------------------------------------------ report
    def fps_of(ci, mi, core=False):
        return C.median(r["core_fps" if core else "fps"] for _, r in runs.get((ci, mi), []))

    def paired_ratio(mi_a, mi_b, cis):
        """median over (clip, repeat) of fps[a] / fps[b] from the same repeat."""
        vals = []
        for ci in cis:
            ra = dict(runs.get((ci, mi_a), []))
            rb = dict(runs.get((ci, mi_b), []))
            vals += [ra[r]["fps"] / rb[r]["fps"] for r in ra if r in rb]
        return C.median(vals)

    out = [f"## steadyframe vs peers: {len(clips)} synthetic clips, {w}x{h}, {a.frames} frames, path {a.path}, "
           f"photo {a.photo}, motion blur {a.blur:g}, h264 in\n", C.environment(),
           f"Load average at start of timing: {load_start}; after timing: {load_mid}; at end: {C.loadavg()}. "
           f"{a.repeat} repeat(s); fps are medians. h264 output at crf {crf}, preset {preset} for steadyframe, "
           f"vid.stab and the transcode; python vidstab writes MJPG .avi (OpenCV VideoWriter, no h264).\n"]
    out.append(f"Command: `{C.command(__name__, argv)}`\n")
    for n in notes:
        out.append(f"> {n}\n")

    out.append("### Per clip\n")
    rows = []
    for ci, clip in enumerate(clips):
        for mi, (label, kind, _) in enumerate(methods):
            rs = runs.get((ci, mi))
            if not rs:
                rows.append([clip["name"], label, None, None, None, "failed"])
                continue
            last = rs[-1][1]
            j = jit.get((ci, mi))
            ok = last["frames"] == last["input_frames"]
            rows.append([clip["name"], label, f"{j[0]:.3f}" if j else None, fps_of(ci, mi), fps_of(ci, mi, core=True),
                         f"{last['frames']}/{last['input_frames']}" + ("" if ok else " (NO)")])
    out.append(C.table(["clip", "stabilizer", "residual jitter px", "fps (command)", "fps (core call)",
                        "frames out/in"], rows))

    out.append("\n### Summary\n")
    cis = list(range(len(clips)))
    sf_mi = 0
    sf_j = [jit[(ci, sf_mi)][0] for ci in cis if (ci, sf_mi) in jit]
    sf_jmean = sum(sf_j) / len(sf_j) if sf_j else float("nan")
    rows = []
    summary = {}
    for mi, (label, kind, _) in enumerate(methods):
        js = [jit[(ci, mi)][0] for ci in cis if (ci, mi) in jit]
        jmean = sum(js) / len(js) if len(js) == len(cis) else float("nan")
        allf = [r["fps"] for ci in cis for _, r in runs.get((ci, mi), [])]
        allc = [r["core_fps"] for ci in cis for _, r in runs.get((ci, mi), [])]
        over = [r["seconds"] - r["core_s"] for ci in cis for _, r in runs.get((ci, mi), [])]
        frames_ok = all(rs[-1][1]["frames"] == rs[-1][1]["input_frames"]
                        for ci in cis for rs in [runs.get((ci, mi), [(0, {"frames": -1, "input_frames": 0})])])
        fr = paired_ratio(sf_mi, mi, cis) if mi != sf_mi else 1.0
        jr = sf_jmean / jmean if jmean and jmean == jmean else float("nan")
        summary[label] = {"jitter": jmean, "fps": C.median(allf), "core_fps": C.median(allc), "fps_ratio": fr,
                          "jitter_ratio": jr}
        rows.append([label, f"{jmean:.3f}", C.median(allf), C.spread(allf), C.median(allc),
                     C.median(over) if kind in ("sf", "vspy") else None, fr, jr,
                     "yes" if frames_ok else "NO"])
    out.append(C.table(["stabilizer", "mean residual jitter px", "median fps (command)", "fps range",
                        "median fps (core)", "start-up s (command - core)", "steadyframe fps / this fps", "steadyframe jitter / this jitter",
                        "frames out == in (all clips)"], rows))
    out.append("\nsteadyframe fps / this fps: median over clips and repeats of the ratio within the same repeat "
               "(command wall times). Jitter ratio: ratio of the mean residual jitters (< 1: steadyframe leaves less).")

    sf = summary.get("steadyframe")
    vs = [lab for lab in summary if lab.startswith("vid.stab")]
    if sf and vs:
        fast = all(summary[lab]["fps_ratio"] >= 1.0 for lab in vs)
        out.append(f"\nTarget 'default steadyframe end to end at least as fast as vid.stab's two passes': "
                   f"{'met' if fast else 'NOT met'} (fps ratios: "
                   + ", ".join(f"{lab}: {summary[lab]['fps_ratio']:.2f}" for lab in vs) + ").")
    peers = [lab for lab in summary if lab.startswith(("vid.stab", "python vidstab"))]
    if sf and peers and not a.no_jitter:
        lower = all(summary[lab]["jitter_ratio"] < 1.0 for lab in peers)
        out.append(f"Target 'lower residual jitter than both peers': {'met' if lower else 'NOT met'} (jitter ratios: "
                   + ", ".join(f"{lab}: {summary[lab]['jitter_ratio']:.2f}" for lab in peers) + ").")
    if failures:
        out.append("\nFailures:\n" + "\n".join(f"- {f}" for f in failures))
    report = "\n".join(out) + "\n"
    print(report)
    if a.out:
        Path(a.out).write_text(report)
        raw = {"args": vars(a), "clips": clips, "methods": [m[0] for m in methods], "summary": summary,
               "runs": {f"{clips[ci]['name']}|{methods[mi][0]}": [r for _, r in v] for (ci, mi), v in runs.items()},
               "jitter": {f"{clips[ci]['name']}|{methods[mi][0]}": v for (ci, mi), v in jit.items()},
               "failures": failures}
        Path(str(a.out) + ".json").write_text(json.dumps(raw, indent=1, default=str))
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
