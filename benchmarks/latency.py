"""Added latency of live stabilization per channel at 640x480.

Added latency = frame captured -> its stabilized frame available.  With a
lookahead of N frames it is N frame periods of waiting plus the processing of
one frame; the table gives the processing per frame (median and p95, the
target is under 20 ms for klt and orb) and the end-to-end added latency
measured while a simulated 30 fps camera is played in real time.

    .venv/bin/python -m benchmarks latency [--frames 90] [--latency-frames 3] [--channels klt,orb,sift,akaze]
"""

from __future__ import annotations

import time

import numpy as np

from . import _common as C

from steadyframe.bench.synth import SynthSpec, synthesize
from steadyframe.live import LiveSession, LiveStabilizer, SimulatedCamera


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--frames", type=int, default=90, help="frames of the simulated camera (default 90)")
    ap.add_argument("--latency-frames", type=int, default=3, help="lookahead in frames (default 3)")
    ap.add_argument("--fps", type=float, default=30.0, help="camera frame rate (default 30)")
    ap.add_argument("--channels", default="klt,orb,sift,akaze", help="comma list (default klt,orb,sift,akaze)")
    ap.add_argument("--preset", default="realtime", help="settings preset (default realtime)")
    a = ap.parse_args(argv)
    clip = synthesize(SynthSpec(size=(640, 480), n_frames=a.frames, fps=a.fps, path="pan", jitter="vibration",
                                intensity="high", seed=1))
    frames = list(clip.shaky_frames())
    la = a.latency_frames
    print(f"640x480, {a.frames} frames, preset {a.preset}, lookahead {la} frames "
          f"({1000 * la / a.fps:.1f} ms at {a.fps:g} fps)")
    head = (f"{'channel':<8} {'process ms':>10} {'p95 ms':>8} {'target':>8} "
            f"{'added latency ms (real time)':>29} {'p95':>7} {'dropped':>8}")
    print(f"Command: `{C.command(__name__, argv)}`")
    print(head)
    print("-" * len(head))
    for ch in a.channels.split(","):
        st = LiveStabilizer(preset=a.preset, latency_frames=la, channel=ch)
        proc = []
        for f in frames:
            t0 = time.perf_counter()
            st.push(f)
            proc.append(time.perf_counter() - t0)
        proc_ms = 1000 * np.asarray(proc[5:])
        with LiveSession(SimulatedCamera(frames, a.fps, ends=True), preset=a.preset, latency_frames=la,
                         channel=ch, keep=True) as s:
            s.wait(a.frames / a.fps * 3 + 10)
        lat = 1000 * np.asarray([o.latency for o in s.outputs[5:-la or None]])
        med = float(np.median(proc_ms))
        ok = "ok" if med < 20 else "over"
        print(f"{ch:<8} {med:>10.1f} {np.percentile(proc_ms, 95):>8.1f} {ok:>8} "
              f"{np.median(lat):>29.1f} {np.percentile(lat, 95):>7.1f} {s.stats()['dropped']:>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
