"""SuperPoint beside ORB / SIFT / AKAZE / KLT: repeatability, homography accuracy, speed.

    .venv/bin/python -m benchmarks superpoint [--weights FILE] [--threads 2] [--json out.json]

Needs the ``deep`` extra (PyTorch); ONNX rows need the ``onnx`` extra and ALIKED
rows the ``aliked`` extra.

1. **Held-out warped pairs**: each photograph in
   ``steadyframe.features.superpoint.train.TEST_PHOTOS`` (never used in training)
   is resized to ``--size`` (default 320x240) and warped by ``--pairs`` random
   homographies (rotation <= 10 deg, scale 0.9-1.1, mild perspective, shift <= 5 %,
   seed 1234; training uses other photographs).  Per channel:

   * *repeatability* (as defined for SuperPoint by DeTone et al.): keypoints of each image mapped into
     the other by the true homography; the fraction (inside the other image)
     with a keypoint of the other image within 3 px, averaged both ways.
     ``max_keypoints=500`` for every channel; KLT's Shi-Tomasi corners are its
     keypoints.
   * *homography accuracy*: the channel's correspondences (``pair``; KLT tracks),
     ``cv2.findHomography`` RANSAC (3 px), mean error of the four image corners;
     the fraction of pairs under 1 / 3 / 5 px and the median error.

2. **Speed at 640x480**: 40 frames of a held-out photo with random shake, each
   prepared as the pipeline does (grey, the default analysis width, Gaussian
   denoise), then ``channel.step``; ms per frame for preparation, the channel
   and the robust fit (affine RANSAC), and fps of the three together.
   SuperPoint plain (analysis width, and ``deep_width`` 320), hybrid (keyframe
   every ``--interval`` frames), each with PyTorch and, where onnxruntime is
   installed, with the ONNX export (``deep_runtime="onnx"``); ALIKED where the
   ``aliked`` extra is installed.  ``--threads`` threads for torch,
   onnxruntime's default (all cores) for ONNX.

3. **End to end**: ``steadyframe.api.stabilize`` on a synthetic 640x480
   handheld-medium clip (``--e2e-frames``, h264 in and out) for klt, superpoint
   plain and hybrid (torch and ONNX; the network on the whole analysis frame): fps and residual jitter against the
   ideal clip, and the jitter of each mode relative to plain superpoint (the
   hybrid mode should stay within 10 % of it).  "plain" rows run the network
   on every frame (``hybrid_interval=0``); rows without a width run it on the
   whole analysis frame (``deep_width=8192``: wider than any analysis frame).

4. **Defaults** (``--defaults``: only this section, no PyTorch needed):
   ``stabilize`` on a synthetic 640x360 handheld-medium panning clip
   (``--defaults-frames``) with the ORB channel, ``--channel superpoint`` at its
   defaults (ONNX runtime, hybrid keyframe every 5 frames, network input
   256 px wide), and the alternatives (the network on the whole 400 px
   analysis frame, a keyframe every 10 frames, the network on every frame).  Each repeat
   (``--repeat``) runs every variant once in a rotated order; the table gives
   the median fps end to end (and its range), the residual jitter against the
   ideal clip and its change relative to ORB's.

Ends with the tables in Markdown.
"""

from __future__ import annotations

import json
import os
import sys
import time

import cv2
import numpy as np

from . import _common as C


def _homography(rng, w, h):
    from steadyframe.features.superpoint.train import random_homography

    return random_homography(rng, h, w, max_angle=10.0, scale=(0.9, 1.1), persp=0.04, shift=0.05)


def _warp_pts(H, p):
    if len(p) == 0:
        return np.zeros((0, 2))
    q = np.c_[p, np.ones(len(p))] @ H.T
    return q[:, :2] / q[:, 2:3]


def _keypoints(ch, g):
    if ch.name == "klt":
        from steadyframe.features.klt import _NO_POINTS

        return ch._detect(g, _NO_POINTS, ch.cfg.max_keypoints)
    return ch.detect(g).xy


def _repeat(pa, pb, H, w, h, eps=3.0):
    def one(p, q, M):
        if len(p) == 0 or len(q) == 0:
            return 0.0
        pw = _warp_pts(M, p)
        inside = (pw[:, 0] >= 0) & (pw[:, 0] <= w - 1) & (pw[:, 1] >= 0) & (pw[:, 1] <= h - 1)
        pw = pw[inside]
        if len(pw) == 0:
            return 0.0
        d = np.sqrt(((pw[:, None, :] - q[None, :, :]) ** 2).sum(-1)).min(1)
        return float((d <= eps).mean())

    return 0.5 * (one(pa, pb, H) + one(pb, pa, np.linalg.inv(H)))


def _corner_error(Hest, H, w, h):
    if Hest is None:
        return float("inf")
    c = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float64)
    return float(np.linalg.norm(_warp_pts(Hest, c) - _warp_pts(H, c), axis=1).mean())


def _channel(name, args, **kw):
    from steadyframe.config import ChannelConfig
    from steadyframe.features import make_channel

    extra = {}
    if name == "superpoint":
        extra = dict(nms=args.nms, weights=args.weights or "")
    return make_channel(ChannelConfig(name=name, **{**extra, **kw}))


def bench_pairs(args, names):
    from steadyframe.bench.photos import load_photo
    from steadyframe.features.superpoint.train import TEST_PHOTOS

    w, h = args.size
    rng = np.random.default_rng(1234)
    pairs = []
    for photo in TEST_PHOTOS:
        g = cv2.resize(cv2.cvtColor(load_photo(photo), cv2.COLOR_BGR2GRAY), (w, h), interpolation=cv2.INTER_AREA)
        for _ in range(args.pairs):
            H = _homography(rng, w, h)
            g2 = cv2.warpPerspective(g, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)
            pairs.append((photo, g, g2, H))
    out = {}
    for name in names:
        label, name, kw = name if isinstance(name, tuple) else (name, name, {})
        ch = _channel(name, args, max_keypoints=500, **kw)
        rep, err = [], []
        for photo, g, g2, H in pairs:
            rep.append(_repeat(_keypoints(ch, g), _keypoints(ch, g2), H, w, h))
            c = ch.pair(g, g2)
            Hest = None
            if len(c) >= 8:
                Hest, _ = cv2.findHomography(c.src, c.dst, cv2.RANSAC, 3.0)
            err.append(_corner_error(Hest, H, w, h))
        e = np.array(err)
        out[label] = {"repeatability": float(np.mean(rep)), "median_corner_err": float(np.median(e)),
                     **{f"acc@{t}px": float((e <= t).mean()) for t in (1, 3, 5)}, "pairs": len(pairs)}
        r = out[label]
        print(f"  {label:30s} rep {r['repeatability']:.3f}  acc@1 {r['acc@1px']:.2f}  "
              f"acc@3 {r['acc@3px']:.2f}  acc@5 {r['acc@5px']:.2f}  "
              f"median {r['median_corner_err']:.2f} px", flush=True)
    return out


def bench_speed(args, modes):
    from steadyframe.analysis import prepare_gray
    from steadyframe.bench.photos import load_photo
    from steadyframe.config import AnalysisConfig

    rng = np.random.default_rng(7)
    base = cv2.resize(load_photo("coffee"), (700, 530), interpolation=cv2.INTER_AREA)
    frames = []
    for i in range(args.frames):
        m = cv2.getRotationMatrix2D((350, 265), float(rng.normal(0, 0.5)), 1.0)
        m[:, 2] += rng.normal(0, 3, 2) - (30, 25)
        frames.append(cv2.warpAffine(base, m, (640, 480), flags=cv2.INTER_LINEAR))
    acfg = AnalysisConfig()
    out = {}
    for label, name, kw in modes:
        ch = _channel(name, args, **kw)
        ch.reset()
        tp = tc = tf = 0.0
        nk = []
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            g, _ = prepare_gray(f, acfg)
            t1 = time.perf_counter()
            c = ch.step(g)
            t2 = time.perf_counter()
            if len(c) >= 3:
                cv2.estimateAffine2D(c.src, c.dst, method=cv2.RANSAC, ransacReprojThreshold=2.0)
            t3 = time.perf_counter()
            if i == 0:
                continue  # warm-up frame
            tp += t1 - t0; tc += t2 - t1; tf += t3 - t2
            nk.append(len(c))
        n = len(frames) - 1
        tot = (tp + tc + tf) / n
        out[label] = {"prepare_ms": 1e3 * tp / n, "channel_ms": 1e3 * tc / n, "fit_ms": 1e3 * tf / n,
                      "total_ms": 1e3 * tot, "fps": 1.0 / tot, "matches": float(np.mean(nk)),
                      "analysis": f"{g.shape[1]}x{g.shape[0]}"}
        print(f"  {label:28s} prepare {out[label]['prepare_ms']:6.1f}  channel {out[label]['channel_ms']:7.1f}  "
              f"fit {out[label]['fit_ms']:5.1f} ms   {out[label]['fps']:6.2f} fps  ({out[label]['matches']:.0f} matches)",
              flush=True)
    return out


def _available(name: str) -> bool:
    """Whether the channel (or ``onnx``: the ONNX runtime) can be built here."""
    try:
        if name == "onnx":
            import onnx  # noqa: F401
            import onnxruntime  # noqa: F401
            return True
        if name == "aliked":
            from steadyframe.features.aliked import load_aliked

            load_aliked("aliked-t16", 16)
            return True
    except Exception:  # noqa: BLE001 - missing optional packages
        return False
    return True


def bench_e2e(args, modes):
    """``stabilize`` on a synthetic 640x480 clip per mode: fps end to end and residual jitter."""
    import tempfile

    from steadyframe.api import stabilize
    from steadyframe.bench import SynthSpec, residual_jitter_files

    spec = SynthSpec(size=(640, 480), n_frames=args.e2e_frames, jitter="handheld", intensity="medium",
                     path="static", seed=11)
    clip = C.synth_clip(spec)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, opts in modes:
            dst = os.path.join(tmp, "out.mp4")
            t0 = time.perf_counter()
            r = stabilize(str(clip["shaky"]), dst, **opts)
            secs = time.perf_counter() - t0
            jit = residual_jitter_files(dst, str(clip["ideal"])).rms_px
            out[label] = {"fps": r.summary["frames_out"] / secs, "jitter_px": float(jit),
                          "fell_back": r.summary["fell_back"], "frames": r.summary["frames_out"]}
            print(f"  {label:34s} {out[label]['fps']:6.2f} fps  jitter {jit:.3f} px  "
                  f"fell back {r.summary['fell_back']}", flush=True)
    return out


#: (label, stabilize options) of the defaults section; the first is the reference.
DEFAULT_VARIANTS = (
    ("orb", {"channel": "orb"}),
    ("superpoint (defaults: keyframe every 5, network at 256 px)", {"channel": "superpoint"}),
    ("superpoint keyframe every 5, network at the analysis width",
     {"channel": "superpoint", "deep_width": 8192}),
    ("superpoint keyframe every 10", {"channel": "superpoint", "hybrid_interval": 10}),
    ("superpoint every frame (network at 256 px)", {"channel": "superpoint", "hybrid_interval": 0}),
)


def bench_defaults(args, variants=DEFAULT_VARIANTS) -> dict:
    """End-to-end fps (each repeat runs every variant once, rotated) and residual jitter
    of ``stabilize`` on a 640x360 synthetic clip; the first variant is the reference."""
    import tempfile

    from steadyframe.api import stabilize
    from steadyframe.bench import SynthSpec, residual_jitter_files

    spec = SynthSpec(size=(640, 360), n_frames=args.defaults_frames, jitter="handheld", intensity="medium",
                     path="pan", seed=5)
    clip = C.synth_clip(spec)
    fps = {label: [] for label, _ in variants}
    jitter = {}
    with tempfile.TemporaryDirectory() as tmp:
        order = list(variants)
        for rep in range(args.repeat):
            for label, opts in order[rep % len(order):] + order[:rep % len(order)]:
                dst = os.path.join(tmp, f"{len(jitter)}-{abs(hash(label))}.mp4")
                t0 = time.perf_counter()
                r = stabilize(str(clip["shaky"]), dst, **opts)
                fps[label].append(r.summary["frames_out"] / (time.perf_counter() - t0))
                if label not in jitter:
                    jitter[label] = float(residual_jitter_files(dst, str(clip["ideal"])).rms_px)
                print(f"  {label:40s} {fps[label][-1]:6.2f} fps  jitter {jitter[label]:.3f} px", flush=True)
    return {label: {"fps": C.median(fps[label]), "fps_all": fps[label], "jitter_px": jitter[label]}
            for label, _ in variants}


def _tables(res) -> str:
    def f(x, d=2):
        return "-" if x is None else f"{x:.{d}f}"

    lines = []
    if "pairs" in res:
        lines += ["", "Held-out warped pairs (repeatability, homography accuracy):", "",
                  "| channel | repeatability | acc@1px | acc@3px | acc@5px | median corner err px |",
                  "|---|---|---|---|---|---|"]
        for k, r in res["pairs"].items():
            lines.append(f"| {k} | {f(r['repeatability'], 3)} | {f(r['acc@1px'])} | {f(r['acc@3px'])} | "
                         f"{f(r['acc@5px'])} | {f(r['median_corner_err'])} |")
    if "speed" in res:
        lines += ["", "Channel speed, 640x480 frames (ms per frame):", "",
                  "| mode | analysis | prepare | channel | fit | fps |", "|---|---|---|---|---|---|"]
        for k, r in res["speed"].items():
            lines.append(f"| {k} | {r['analysis']} | {f(r['prepare_ms'])} | {f(r['channel_ms'])} | "
                         f"{f(r['fit_ms'])} | {f(r['fps'])} |")
    if "e2e" in res:
        lines += ["", f"End to end (`stabilize`, 640x480 handheld medium, {res['e2e_frames']} frames, h264 in/out):", "",
                  "| mode | fps | residual jitter px | jitter / plain superpoint | fell back |", "|---|---|---|---|---|"]
        base = res["e2e"].get("superpoint", {}).get("jitter_px")
        for k, r in res["e2e"].items():
            ratio = r["jitter_px"] / base if base else None
            lines.append(f"| {k} | {f(r['fps'])} | {f(r['jitter_px'], 3)} | {f(ratio)} | {r['fell_back']} |")
    if "defaults" in res:
        lines += ["", f"Defaults, end to end (`stabilize`, 640x360 handheld medium pan, {res['defaults_frames']} "
                  f"frames, h264 in/out, median of {res['repeat']} repeats):", "",
                  "| variant | fps | range | residual jitter px | jitter vs ORB |", "|---|---|---|---|---|"]
        base = next(iter(res["defaults"].values()))["jitter_px"]
        for k, r in res["defaults"].items():
            lines.append(f"| {k} | {f(r['fps'], 1)} | {C.spread(r['fps_all'])} | {f(r['jitter_px'], 3)} | "
                         f"{100 * (r['jitter_px'] / base - 1):+.1f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = C.parser(__name__, __doc__)
    p.add_argument("--weights", default="", help="SuperPoint state dict (default: the shipped weights)")
    p.add_argument("--threads", type=int, default=2, help="torch / onnxruntime / OpenCV threads")
    p.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"),
                   help="size of the held-out pairs (default 320 240)")
    p.add_argument("--pairs", type=int, default=5, help="homographies per held-out photo")
    p.add_argument("--frames", type=int, default=40, help="frames of the speed test (default 40)")
    p.add_argument("--e2e-frames", type=int, default=150, help="frames of the end-to-end clip")
    p.add_argument("--interval", type=int, default=5, help="hybrid keyframe interval")
    p.add_argument("--nms", default="fixed", choices=("none", "fixed", "adaptive"),
                   help="SuperPoint non-maximum suppression (default fixed)")
    p.add_argument("--skip-pairs", action="store_true", help="skip the held-out pairs")
    p.add_argument("--skip-speed", action="store_true", help="skip the speed test")
    p.add_argument("--skip-e2e", action="store_true", help="skip the end-to-end runs")
    p.add_argument("--json", default="", help="also write the raw results here")
    p.add_argument("--defaults", action="store_true",
                   help="only the defaults section (end to end on 640x360; no PyTorch needed)")
    p.add_argument("--defaults-frames", type=int, default=150, help="frames of the defaults clip (default 150)")
    p.add_argument("--repeat", type=int, default=2, help="repeats of the defaults section (default 2)")
    args = p.parse_args(argv)
    if args.defaults:
        res = {"load_average": os.getloadavg(), "defaults_frames": args.defaults_frames, "repeat": args.repeat}
        print(f"defaults, end to end on 640x360, load average {os.getloadavg()[0]:.1f}:")
        res["defaults"] = bench_defaults(args)
        return _report(res, argv, args.json)
    try:
        import torch
    except ImportError:
        print("the superpoint benchmark needs PyTorch: .venv/bin/pip install -e '.[deep]'", file=sys.stderr)
        return 2

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    have_onnx, have_aliked = _available("onnx"), _available("aliked")
    res = {"threads": args.threads, "load_average": os.getloadavg(), "torch": torch.__version__,
           "opencv": cv2.__version__, "e2e_frames": args.e2e_frames}
    print(f"torch {torch.__version__}, {args.threads} thread(s), load average {os.getloadavg()[0]:.1f}; "
          f"onnxruntime {'yes' if have_onnx else 'no'}, aliked {'yes' if have_aliked else 'no'}")
    sp = {"weights": args.weights} if args.weights else {}
    if not args.skip_pairs:
        print(f"held-out warped pairs, {args.size[0]}x{args.size[1]}:")
        names = ["orb", "sift", "akaze", "klt", "superpoint"]
        if have_aliked:
            names += [("aliked (n16)", "aliked", {"weights": "aliked-n16"}),
                      ("aliked (t16)", "aliked", {"weights": "aliked-t16"})]
        res["pairs"] = bench_pairs(args, names)
    if not args.skip_speed:
        print("speed, 640x480 frames (analysis width 400):")
        modes = [("orb", "orb", {}), ("sift", "sift", {}), ("akaze", "akaze", {}), ("klt", "klt", {}),
                 ("superpoint", "superpoint", {"hybrid_interval": 0, "deep_width": 8192}),
                 ("superpoint deep_width=320", "superpoint", {"hybrid_interval": 0, "deep_width": 320}),
                 (f"superpoint hybrid N={args.interval}", "superpoint",
                  {"hybrid_interval": args.interval, "deep_width": 8192})]
        if have_onnx:
            modes += [("superpoint onnx", "superpoint", {"deep_runtime": "onnx", "hybrid_interval": 0, "deep_width": 8192}),
                      ("superpoint onnx deep_width=320", "superpoint",
                       {"deep_runtime": "onnx", "hybrid_interval": 0, "deep_width": 320}),
                      ("superpoint onnx deep_width=256", "superpoint",
                       {"deep_runtime": "onnx", "hybrid_interval": 0, "deep_width": 256}),
                      (f"superpoint onnx hybrid N={args.interval}", "superpoint",
                       {"deep_runtime": "onnx", "hybrid_interval": args.interval, "deep_width": 8192})]
        if have_aliked:
            modes += [("aliked (n16)", "aliked", {"weights": "aliked-n16"}),
                      ("aliked (t16)", "aliked", {"weights": "aliked-t16"})]
        res["speed"] = bench_speed(args, modes)
    if not args.skip_e2e:
        print("end to end, stabilize():")
        e2e = [("klt (default)", {}), ("superpoint", dict(channel="superpoint", hybrid_interval=0, deep_width=8192, **sp)),
               (f"superpoint hybrid N={args.interval}",
                dict(channel="superpoint", hybrid_interval=args.interval, deep_width=8192, **sp))]
        if have_onnx:
            e2e += [("superpoint onnx", dict(channel="superpoint", deep_runtime="onnx", hybrid_interval=0, deep_width=8192, **sp)),
                    (f"superpoint onnx hybrid N={args.interval}",
                     dict(channel="superpoint", deep_runtime="onnx", hybrid_interval=args.interval, deep_width=8192,
                          **sp))]
        res["e2e"] = bench_e2e(args, e2e)
    return _report(res, argv, args.json)


def _report(res: dict, argv, json_path: str) -> int:
    """Print the tables and the command that produced them; write the raw results to ``json_path`` if given."""
    print(_tables(res))
    print(f"\nCommand: `{C.command(__name__, argv)}`")
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
