"""Peak memory of an offline stabilization of a long clip (target: < 1 GB).

    .venv/bin/python -m benchmarks memory                  # 10-minute and 1-minute 640x480 clips
    .venv/bin/python -m benchmarks memory --minutes 3      # a shorter long clip
    .venv/bin/python -m benchmarks memory --quick          # 0.5 and 0.1 minutes (smoke run)

Synthesizes a 640x480, 30 fps, handheld-medium clip (``steadyframe.bench``,
shaky frames only, h264 crf 18 preset veryfast; cached in
``benchmarks/_work/synth``: the 10-minute clip is a few hundred MB and takes
minutes to make), then stabilizes it with ``steadyframe.api.stabilize(src,
dst)`` (default settings, offline two-pass, h264 output into a temporary
folder) in a child process, and reports:

* peak RSS of the child: ``ru_maxrss`` from ``os.wait4`` on that very child
  (kernel high-water mark, threads included), cross-checked with ``VmHWM``
  from ``/proc/PID/status``;
* RSS sampled from ``/proc/PID/status`` (every ``--interval`` s) at tenths of
  the run, to show whether memory grows with the clip or stays flat;
* wall time and fps, frames out / frames in;
* the same for a short clip (``--compare-minutes``, default 1) and for a child
  that only imports steadyframe and opens the clip (the fixed footprint), so
  that growth per minute of video is visible.

``--out FILE`` also saves the report (and ``FILE.json``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from . import _common as C

TARGET_BYTES = 1_000_000_000

_CHILD_STAB = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from steadyframe.api import stabilize
r = stabilize(sys.argv[1], sys.argv[2])
print(json.dumps({"seconds": time.perf_counter() - t0, "stabilize_s": r.summary["seconds"],
                  "frames": r.summary["frames"], "frames_out": r.summary["frames_out"],
                  "fell_back": r.summary["fell_back"],
                  "self_maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""

_CHILD_IDLE = r"""
import json, resource, sys
import steadyframe.api, cv2, av, numpy
from steadyframe.io import open_source
with open_source(sys.argv[1]) as s:
    n = s.frame_count
print(json.dumps({"frames": n, "self_maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def _status_kb(pid: int) -> dict:
    out = {}
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(("VmRSS:", "VmHWM:")):
                    k, v = line.split(":", 1)
                    out[k] = int(v.split()[0])
    except OSError:
        pass
    return out


def run_child(code: str, args: list[str], interval: float) -> dict:
    """Run ``python -c code args`` and measure it: peak RSS (wait4), RSS samples, wall time."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    samples: list[tuple[float, int]] = []
    hwm = [0]
    stop = threading.Event()

    def poll():
        while not stop.is_set():
            st = _status_kb(p.pid)
            if "VmRSS" in st:
                samples.append((time.perf_counter() - t0, st["VmRSS"]))
                hwm[0] = max(hwm[0], st.get("VmHWM", 0))
            stop.wait(interval)

    th = threading.Thread(target=poll, daemon=True)
    th.start()
    # read the pipes in threads so a chatty child cannot block, then reap it with wait4
    bufs = {"out": "", "err": ""}

    def drain(stream, key):
        bufs[key] = stream.read()

    readers = [threading.Thread(target=drain, args=(p.stdout, "out")),
               threading.Thread(target=drain, args=(p.stderr, "err"))]
    for r in readers:
        r.start()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    stop.set()
    th.join()
    for r in readers:
        r.join()
    if p.returncode != 0:
        raise RuntimeError(f"child failed (rc={p.returncode}):\n" + "\n".join(bufs["err"].strip().splitlines()[-10:]))
    info = json.loads(bufs["out"].strip().splitlines()[-1])
    return {"wall_s": wall, "maxrss_kb": ru.ru_maxrss, "vmhwm_kb": hwm[0], "samples": samples, **info}


def _mib(kb) -> float:
    return kb / 1024.0


def _deciles(samples, wall):
    """RSS (MiB) at 10 %, 20 %, ... 100 % of the run (last sample at or before each point)."""
    out = []
    for k in range(1, 11):
        t = wall * k / 10
        before = [s for s in samples if s[0] <= t]
        out.append(_mib(before[-1][1]) if before else float("nan"))
    return out


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--quick", action="store_true", help="smoke run: 0.5-minute and 0.1-minute clips")
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the long clip (default 10)")
    ap.add_argument("--compare-minutes", type=float, default=1.0, help="length of the short clip (default 1; 0: none)")
    ap.add_argument("--size", default="640x480", help="WxH (default 640x480)")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--jitter", default="handheld")
    ap.add_argument("--intensity", default="medium")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--interval", type=float, default=0.25, help="RSS polling interval, s (default 0.25)")
    C.add_output_args(ap, jitter=False)
    a = ap.parse_args(argv)
    if a.quick:
        a.minutes, a.compare_minutes = 0.5, 0.1
    log = C.Log(a.quiet)

    from steadyframe.bench import SynthSpec

    w, h = (int(x) for x in a.size.lower().split("x"))
    lengths = [m for m in (a.compare_minutes, a.minutes) if m and m > 0]
    clips = {}
    for m in lengths:
        n = int(round(m * 60 * a.fps))
        spec = SynthSpec(size=(w, h), n_frames=n, fps=a.fps, jitter=a.jitter, intensity=a.intensity, seed=a.seed)
        log(f"clip of {m:g} min ({n} frames): synthesizing unless cached")
        clips[m] = (n, C.synth_clip(spec, ideal=False, encoder_preset="veryfast", log=log)["shaky"])

    load_start = C.loadavg()
    results = {}
    with tempfile.TemporaryDirectory(prefix="sf_memory_") as tmp:
        log("idle child: import steadyframe and open the clip")
        results["idle"] = run_child(_CHILD_IDLE, [str(clips[lengths[0]][1])], a.interval)
        for m in lengths:
            n, src = clips[m]
            dst = Path(tmp) / f"out_{m:g}.mp4"
            log(f"stabilizing the {m:g}-minute clip ({n} frames)")
            results[m] = run_child(_CHILD_STAB, [str(src), str(dst)], a.interval)
            dst.unlink(missing_ok=True)
    load_end = C.loadavg()

    rows = []
    idle = results["idle"]
    rows.append(["import + open only", "-", _mib(idle["maxrss_kb"]), _mib(idle["vmhwm_kb"]), idle["wall_s"], None, "-"])
    for m in lengths:
        r = results[m]
        rows.append([f"stabilize {m:g} min", f"{r['frames_out']}/{clips[m][0]}", _mib(r["maxrss_kb"]),
                     _mib(r["vmhwm_kb"]), r["wall_s"], r["frames_out"] / r["wall_s"], r["fell_back"]])
    out = [f"## steadyframe memory: offline stabilization of long {w}x{h} clips ({a.jitter} {a.intensity}, "
           f"{a.fps:g} fps, h264 in / h264 out, default settings)\n", C.environment(),
           f"Load average at start of the runs: {load_start}; at end: {load_end}.\n"]
    out.append(f"Command: `{C.command(__name__, argv)}`\n")
    out.append(C.table(["run", "frames out/in", "peak RSS MiB (wait4 ru_maxrss)", "peak RSS MiB (VmHWM polled)",
                        "wall s (child, incl. imports)", "fps", "fell back"], rows, digits=1))
    out.append("\n### RSS (MiB) over the run, at tenths of its wall time\n")
    drows = [[f"{m:g} min"] + _deciles(results[m]["samples"], results[m]["wall_s"]) for m in lengths]
    out.append(C.table(["run"] + [f"{k * 10}%" for k in range(1, 11)], drows, digits=0))
    long_m = lengths[-1]
    peak = results[long_m]["maxrss_kb"] * 1024
    out.append("")
    if len(lengths) == 2:
        s, l = lengths
        growth = (_mib(results[l]["maxrss_kb"]) - _mib(results[s]["maxrss_kb"])) / (l - s)
        out.append(f"Growth of peak RSS with clip length: {growth:+.1f} MiB per minute of video "
                   f"(between the {s:g}- and {l:g}-minute clips).")
    out.append(f"Target: peak RSS < 1 GB (10^9 bytes) for the {long_m:g}-minute clip: "
               f"{peak / 1e6:.0f} MB -> {'met' if peak < TARGET_BYTES else 'NOT met'}"
               + ("" if long_m >= 10 else f" (note: measured on {long_m:g} minutes, not 10)") + ".")
    report = "\n".join(out) + "\n"
    print(report)
    if a.out:
        Path(a.out).write_text(report)
        raw = {"args": vars(a), "load_start": load_start, "load_end": load_end,
               "results": {str(k): {kk: vv for kk, vv in v.items()} for k, v in results.items()}}
        Path(str(a.out) + ".json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
