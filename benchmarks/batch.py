"""Throughput of ``steadyframe batch`` on a local Dask cluster: 1 worker against 2 (or more).

    .venv/bin/python -m benchmarks batch                         # 8 clips, 640x360, 150 frames each
    .venv/bin/python -m benchmarks batch --clips 4 --frames 90   # a smaller batch

Synthesizes a batch of different shaky clips (``steadyframe.bench.synth``,
cached under ``benchmarks/_work/synth``), then stabilizes the whole batch with
``steadyframe.batch.run_batch`` on a fresh local cluster of each worker count
(default settings, one single-threaded worker process each), into a temporary
folder.  Prints a Markdown table: wall time end to end (cluster start-up
included), the start-up of a bare cluster of that size measured on its own,
throughput in frames per second and in hours of video stabilized per hour of
wall time (both from the end-to-end time), and the speed-up over the first
worker count.  Then (``--long-frames``, 0 to skip) one long clip of the same
size, with a keyframe every second, stabilized in one piece by
``steadyframe.stabilize`` in this process and split 2 and 4 ways on a local
cluster of 2 workers (``steadyframe.batch.split.stabilize_split``; cluster
start-up not included), with the largest difference of the split run's
corrections from the single run's (pixels at the frame corners).
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

from . import _common as C


def _cluster_start(n: int) -> float:
    from steadyframe.batch import dask_client

    t0 = time.perf_counter()
    with dask_client(workers=n) as client:
        client.wait_for_workers(n)
        t = time.perf_counter() - t0
    return t


def _long_clip(path: Path, w: int, h: int, frames: int, fps: float = 30.0) -> None:
    """A shaky synthetic clip in h264 with a keyframe every second (so it can be cut)."""
    import av

    from steadyframe.bench.synth import SynthSpec, synthesize

    clip = synthesize(SynthSpec(size=(w, h), n_frames=frames, path="pan", jitter="handheld", seed=7))
    with av.open(str(path), "w") as c:
        v = c.add_stream("libx264", rate=int(fps))
        v.width, v.height, v.pix_fmt = w, h, "yuv420p"
        v.codec_context.gop_size = int(fps)
        v.options = {"crf": "18", "preset": "veryfast"}
        for img in clip.shaky_frames():
            for p in v.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                c.mux(p)
        for p in v.encode():
            c.mux(p)


def _corner_error(a, b, w: int, h: int) -> float:
    import numpy as np

    pts = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], float).T
    q = np.einsum("nij,jk->nik", a, pts)
    r = np.einsum("nij,jk->nik", b, pts)
    return float(np.abs(q[:, :2] / q[:, 2:] - r[:, :2] / r[:, 2:]).max())


def _long_rows(tmp: Path, w: int, h: int, frames: int, log) -> list:
    import steadyframe
    from steadyframe.batch import dask_client
    from steadyframe.batch.split import stabilize_split

    src = tmp / "long.mp4"
    _long_clip(src, w, h, frames)
    t0 = time.perf_counter()
    single = steadyframe.stabilize(src, tmp / "long-single.mp4")
    base = time.perf_counter() - t0
    rows = [["one piece (this process)", 1, base, frames / base, 1.0, 0.0]]
    log(f"long clip in one piece: {base:.1f} s")
    with dask_client(workers=2) as client:
        client.wait_for_workers(2)
        for n in (2, 4):
            t0 = time.perf_counter()
            s = stabilize_split(src, tmp / f"long-split{n}.mp4", client, segments=n)
            wall = time.perf_counter() - t0
            err = _corner_error(s["plan"].correction, single.plan.correction, w, h)
            rows.append([f"split {n} ways ({s['analysis']} analysis)", 2, wall, frames / wall, base / wall, err])
            log(f"long clip split {n} ways: {wall:.1f} s")
    return rows


def main(argv=None) -> int:
    """Run the benchmark; print its Markdown report; return 0."""
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--clips", type=int, default=8, help="clips in the batch (default 8)")
    ap.add_argument("--frames", type=int, default=150, help="frames per clip (default 150)")
    ap.add_argument("--size", default="640x360", help="frame size WxH (default 640x360)")
    ap.add_argument("--workers", default="1,2", help="worker counts to compare, comma-separated (default 1,2)")
    ap.add_argument("--long-frames", type=int, default=600, help="frames of the long clip (default 600; 0: skip)")
    C.add_output_args(ap, jitter=False)
    args = ap.parse_args(argv)
    log = C.Log(args.quiet)
    env = C.environment()
    from steadyframe.batch import run_batch
    from steadyframe.bench.synth import SynthSpec

    w, h = (int(v) for v in args.size.lower().split("x"))
    counts = [int(v) for v in args.workers.split(",")]
    jitters = ("handheld", "vibration", "impacts")
    specs = [SynthSpec(size=(w, h), n_frames=args.frames, path=("pan", "static")[i % 2],
                       jitter=jitters[i % 3], intensity="medium", seed=100 + i) for i in range(args.clips)]
    clips = [C.synth_clip(s, ideal=False, encoder_preset="veryfast", log=log)["shaky"] for s in specs]
    rows, raw = [], []
    with tempfile.TemporaryDirectory(prefix="sf-batch-bench-") as tmp:
        src = Path(tmp) / "in"
        src.mkdir()
        for i, c in enumerate(clips):
            shutil.copy(c, src / f"clip{i:03d}.mp4")
        video_s = args.clips * args.frames / specs[0].fps
        base = None
        for n in counts:
            start = _cluster_start(n)
            log(f"{n} worker(s): bare cluster start {start:.1f} s; stabilizing {args.clips} clips")
            t0 = time.perf_counter()
            res = run_batch([src], Path(tmp) / f"out{n}", workers=n)
            wall = time.perf_counter() - t0
            if res.failed:
                print(f"batch with {n} workers: {res.failed} file(s) failed: {res.failures[0][1]}", file=sys.stderr)
                return 1
            fps = res.frames / wall
            base = base or wall
            rows.append([n, wall, start, fps, video_s / wall, base / wall])
            raw.append({"workers": n, "wall_s": wall, "cluster_start_s": start, "frames": res.frames, "fps": fps})
            log(f"{n} worker(s): {wall:.1f} s, {fps:.1f} frames/s")
        long_rows = _long_rows(Path(tmp), w, h, args.long_frames, log) if args.long_frames else []
    report = "\n\n".join([
        f"Command: `{C.command(__name__, argv)}`",
        env,
        f"Batch: {args.clips} synthetic clips of {w}x{h}, {args.frames} frames at {specs[0].fps:g} fps "
        f"({video_s:.0f} s of video), default settings.",
        C.table(["workers", "wall s", "cluster start s", "frames/s", "hours of video per hour", "speed-up"], rows),
    ] + ([f"One clip of {w}x{h}, {args.long_frames} frames, a keyframe every second:",
          C.table(["run", "workers", "wall s", "frames/s", "speed-up", "corrections vs one piece (px)"],
                  long_rows, digits=3)] if long_rows else []))
    print(report)
    if args.out:
        Path(args.out).write_text(report + "\n")
        Path(args.out + ".json").write_text(json.dumps(raw, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
