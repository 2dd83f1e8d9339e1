"""Time the peers (vid.stab via ffmpeg, python vidstab, plain transcode) on clips.

    python3 -m benchmarks peer_timings [CLIP ...] [--repeat 2] [--json out.json]

Default clips: the 480x360 plaza walk and two 640x360 clips from the real-clip
folder (``shared/data/real`` beside the repository) when it is there, plus a
synthetic 640x360 shaken testsrc2 clip (made here).  Standard library and
ffmpeg only: any Python 3 runs it.
Reports the best of --repeat runs per configuration, in frames per second
(end to end: decode + stabilize + encode; for python vidstab, the
VidStab.stabilize() call: OpenCV decode + MJPG .avi encode).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from . import _common as C
from . import _peers

DEFAULT_REAL = ["handheld_walk_plaza_mild_480x360.mp4", "handheld_walk_forest_trail_640x360.mp4",
                "vehicle_lowmount_racetrack_640x360.mp4"]


def synthetic_clip(dst: Path, seconds: int = 20) -> Path:
    """640x360 testsrc2, shaken by a sinusoidal crop, H.264 veryfast crf 18, 30 fps."""
    if dst.exists():
        return dst
    dst.parent.mkdir(parents=True, exist_ok=True)
    vf = ("crop=w=640:h=360:x='40+22*sin(2*PI*t*1.1)+9*sin(2*PI*t*4.3)':"
          "y='30+16*sin(2*PI*t*0.9+1)+7*sin(2*PI*t*5.1)'")
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi",
                    "-i", f"testsrc2=size=720x420:rate=30:duration={seconds}", "-vf", vf,
                    "-c:v", "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p",
                    str(dst)], check=True)
    return dst


def configs():
    for preset in ("veryfast", None):  # None = libx264 default, medium
        tag = preset or "medium"
        yield f"transcode[{tag}]", "mp4", lambda s, d, p=preset: _peers.run_transcode_ffmpeg(s, d, preset=p)
        yield (f"vidstab_ffmpeg[s8a15,sm30,{tag}]", "mp4",
               lambda s, d, p=preset: _peers.run_vidstab_ffmpeg(s, d, preset=p))
        yield (f"vidstab_ffmpeg[defaults,{tag}]", "mp4",
               lambda s, d, p=preset: _peers.run_vidstab_ffmpeg(s, d, preset=p, defaults=True))
    yield "vidstab_python[GFTT,sw30,MJPG.avi]", "avi", lambda s, d: _peers.run_vidstab_python(s, d)


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("clips", nargs="*", help="clips to time (default: see above)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per configuration; the best is kept (default 2)")
    ap.add_argument("--json", default=None, help="also write the rows here")
    ap.add_argument("--no-python", action="store_true", help="skip python vidstab")
    a = ap.parse_args(argv)
    real = C.real_data_dir()
    avail = _peers.peers_available()
    print(json.dumps(avail))
    out_dir = _peers.WORK_DIR / "timings"
    clips = [Path(c) for c in a.clips] or (
        [real / c for c in DEFAULT_REAL if (real / c).exists()]
        + [synthetic_clip(_peers.WORK_DIR / "clips" / "synth_testsrc2_shaky_640x360.mp4")])
    rows = []
    for clip in clips:
        n_in = _peers.count_frames(clip)
        print(f"\n== {clip.name}  ({n_in} frames)")
        for name, ext, fn in configs():
            if name.startswith("vidstab_python") and (a.no_python or not avail["vidstab_python"]):
                continue
            best = None
            for _ in range(a.repeat):
                r = fn(clip, out_dir / f"{clip.stem}.{name.split('[')[0]}.{ext}")
                secs = r.get("stabilize_s", r["seconds"])
                if best is None or secs < best[0]:
                    best = (secs, r)
            secs, r = best
            row = {"clip": clip.name, "peer": name, "seconds": round(secs, 3),
                   "fps": round(r["frames"] / secs, 1), "frames": r["frames"],
                   "input_frames": r["input_frames"], "frame_offset": r["frame_offset"]}
            if "detect_s" in r:
                row["detect_fps"] = round(r["input_frames"] / r["detect_s"], 1)
                row["transform_fps"] = round(r["frames"] / r["transform_s"], 1)
            if "stabilize_s" in r:
                row["subprocess_s"] = round(r["seconds"], 3)
            rows.append(row)
            extra = "".join(f"  {k}={row[k]}" for k in ("detect_fps", "transform_fps", "subprocess_s")
                            if k in row)
            print(f"  {name:36s} {row['fps']:7.1f} fps  {secs:6.2f} s  "
                  f"frames {r['frames']}/{r['input_frames']}{extra}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
