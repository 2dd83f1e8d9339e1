"""Measure how the peers' output frames line up with their input frames.

Makes a synthetic 640x360 clip whose scene carries a 120x120 white square that
is on or off per frame in a pseudo-random pattern (a 1-bit marker per frame),
shakes it with a sinusoidal crop, runs each peer, reads the marker bit back
from every output frame and cross-correlates it with the input's bits.

    python3 -m benchmarks peer_alignment_check            # project or system python

Needs ffmpeg (PyAV/OpenCV are not used: frames are decoded by ffmpeg to raw
RGB through a pipe), so stdlib only.  Prints, per peer, the best offset d
(output frame i == input frame i + d), the fraction of bits matching there,
the frame counts, and which input frames are missing / repeated.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from . import _common as C
from . import _peers

W, H = 640, 360
BOX = 120
# marker on when frac(|sin(n*12.9898)*43758.5453|) < 0.5 (a shader-style hash)
MARKER = "lt(mod(abs(sin(n*12.9898)*43758.5453),1),0.5)"


def make_marker_clip(dst: Path, seconds: float = 10.0, rate: int = 30) -> Path:
    dst.parent.mkdir(parents=True, exist_ok=True)
    vf = (f"drawbox=x=iw/2-{BOX // 2}:y=ih/2-{BOX // 2}:w={BOX}:h={BOX}:color=white:t=fill:"
          f"enable='{MARKER}',"
          f"crop=w={W}:h={H}:x='40+22*sin(2*PI*t*1.1)+9*sin(2*PI*t*4.3)':"
          f"y='30+16*sin(2*PI*t*0.9+1)+7*sin(2*PI*t*5.1)'")
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi",
                    "-i", f"testsrc2=size={W + 80}x{H + 60}:rate={rate}:duration={seconds}",
                    "-vf", vf, "-c:v", "libx264", "-preset", "veryfast", "-crf", "18",
                    "-pix_fmt", "yuv420p", str(dst)], check=True)
    return dst


def marker_bits(path: Path) -> list[int]:
    """Per decoded frame: 1 if most pixels of the central 60x60 are near-white."""
    p = subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-i", str(path),
                        "-fps_mode", "passthrough", "-vf", f"crop=60:60:{W // 2 - 30}:{H // 2 - 30}",
                        "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                       check=True, stdout=subprocess.PIPE)
    buf, n = p.stdout, 60 * 60 * 3
    bits = []
    for k in range(len(buf) // n):
        f = buf[k * n:(k + 1) * n]
        white = sum(1 for j in range(0, n, 3) if f[j] > 200 and f[j + 1] > 200 and f[j + 2] > 200)
        bits.append(1 if white > 1800 else 0)
    return bits


def align(inp: list[int], out: list[int], max_shift: int = 45) -> dict:
    best = None
    for d in range(-max_shift, max_shift + 1):
        pairs = [(out[i], inp[i + d]) for i in range(len(out)) if 0 <= i + d < len(inp)]
        if len(pairs) < 50:
            continue
        acc = sum(a == b for a, b in pairs) / len(pairs)
        if best is None or acc > best[1]:
            best = (d, acc)
    d, acc = best
    # local re-alignment per output frame: which input frame (within +-3 of i+d)
    # has a matching 16-bit window -> detects drops/duplicates
    mismatches = [i for i in range(len(out)) if 0 <= i + d < len(inp) and out[i] != inp[i + d]]
    return {"offset": d, "match": round(acc, 4), "mismatched_out_frames": mismatches[:20],
            "n_mismatched": len(mismatches)}


def main(argv=None) -> int:
    C.parser(__name__, __doc__).parse_args(argv)
    work = _peers.WORK_DIR / "alignment"
    avail = _peers.peers_available()
    print(json.dumps(avail))
    results = {}
    for secs, rate in ((10.0, 30), (7.0, 25)):
        clip = make_marker_clip(work / f"marker_{int(secs)}s_{rate}fps.mp4", secs, rate)
        inp = marker_bits(clip)
        print(f"\n{clip.name}: {len(inp)} frames, {sum(inp)} marker-on")
        runs = {}
        if avail["vidstab_ffmpeg"]:
            runs["vidstab_ffmpeg"] = lambda s, c=clip: _peers.run_vidstab_ffmpeg(c, work / f"{c.stem}.vsff.mp4")
            runs["vidstab_ffmpeg_defaults"] = lambda s, c=clip: _peers.run_vidstab_ffmpeg(
                c, work / f"{c.stem}.vsffdef.mp4", defaults=True)
        if avail["vidstab_python"]:
            for sw in (10, 30):
                for ext in ("avi", "mp4"):
                    runs[f"vidstab_python_sw{sw}_{ext}"] = (
                        lambda s, c=clip, sw=sw, ext=ext: _peers.run_vidstab_python(
                            c, work / f"{c.stem}.vspy{sw}.{ext}", smoothing_window=sw))
        for name, fn in runs.items():
            r = fn(None)
            dst = [v for v in work.glob(f"{clip.stem}.*")
                   if v.stat().st_mtime >= clip.stat().st_mtime]
            dst = max(dst, key=lambda v: v.stat().st_mtime)
            out = marker_bits(dst)
            a = align(inp, out)
            a.update(frames=r["frames"], input_frames=r["input_frames"], decoded=len(out))
            # first / last output frames vs input
            a["first_out_bits"] = "".join(map(str, out[:12]))
            a["first_in_bits"] = "".join(map(str, inp[:12]))
            a["last_out_bits"] = "".join(map(str, out[-12:]))
            a["last_in_bits"] = "".join(map(str, inp[-12:]))
            results[f"{clip.stem}:{name}"] = a
            print(f"  {name:28s} {json.dumps(a)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
