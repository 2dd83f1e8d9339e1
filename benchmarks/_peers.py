"""Run the peer stabilizers as subprocesses, for the peer-comparison benchmarks.

Stdlib only, and no steadyframe import: the benchmarks import it
(``from . import _peers``) and compare against what these functions write.
``python -m benchmarks._peers [SRC]`` says which peers are installed and, given
a clip, runs each once.

Peers (install with ``bash benchmarks/setup_peers.sh``):

* ``vidstab_ffmpeg``: vid.stab (libvidstab) through Debian's ffmpeg, two passes:
  ``vidstabdetect`` writes a .trf file, ``vidstabtransform`` reads it and the
  result is encoded H.264 (libx264, yuv420p).
* ``vidstab_python``: PyPI ``vidstab`` 1.7.4 (OpenCV, Nghia Ho's method),
  run inside its own venv ``benchmarks/_work/peer-venv`` through
  ``benchmarks/_vidstab_runner.py``.  It writes with OpenCV's VideoWriter:
  MJPG in .avi (its default) or mp4v in .mp4, both decodable by ffmpeg/PyAV.
* ``transcode_ffmpeg``: a plain H.264 transcode, the I/O cost floor.

Every ``run_*`` returns a dict with at least ``seconds`` (wall time of the
subprocess(es)), ``frames`` (video packets in ``dst``, counted by ffprobe),
``input_frames`` (same for ``src``), ``fps`` (= frames / seconds) and
``frame_offset`` (output frame ``i`` shows input frame ``i + frame_offset``;
0 for every peer here, see ``VIDSTAB_PYTHON_FRAME_OFFSET``).

All ffmpeg runs use ``-fps_mode passthrough`` so that variable-frame-rate
inputs keep a 1:1 frame mapping (ffmpeg would otherwise duplicate/drop frames
to make a constant-rate mp4), ``-an`` (no audio) and ffmpeg's default thread
count.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent
WORK_DIR = BENCH_DIR / "_work"
PEER_VENV = Path(os.environ.get("STEADYFRAME_PEER_VENV", WORK_DIR / "peer-venv"))
RUNNER = BENCH_DIR / "_vidstab_runner.py"
SETUP_HINT = "run `bash benchmarks/setup_peers.sh` (needs root for apt-get)"

FFMPEG = os.environ.get("STEADYFRAME_FFMPEG", "ffmpeg")
FFPROBE = os.environ.get("STEADYFRAME_FFPROBE", "ffprobe")

# Measured with a clip carrying a per-frame binary marker (see
# benchmarks/peer_alignment_check.py): python vidstab 1.7.4 in file mode
# (VidStab.stabilize) writes input frame i as output frame i, no lag, but
# drops the LAST input frame (it has N-1 frame-to-frame transforms for N
# frames; transforms[i] is applied to frame i and the loop stops with
# "Video is longer than available transformations").  Output has N-1 frames.
# The smoothing_window-frame delay only exists in the live API
# (VidStab.stabilize_frame), which the runner does not use.
VIDSTAB_PYTHON_FRAME_OFFSET = 0
VIDSTAB_PYTHON_FRAMES_DROPPED_AT_END = 1


class PeerError(RuntimeError):
    """A peer is missing or its subprocess failed."""


# ----------------------------------------------------------------- helpers
def _peer_python() -> Path:
    return PEER_VENV / "bin" / "python"


def _run(cmd: list[str], what: str) -> float:
    """Run cmd, return wall seconds; raise PeerError with stderr tail on failure."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        tail = "\n".join((p.stderr or "").strip().splitlines()[-15:])
        raise PeerError(f"{what} failed (rc={p.returncode}): {' '.join(cmd)}\n{tail}")
    return dt


def _ffmpeg_base() -> list[str]:
    if shutil.which(FFMPEG) is None:
        raise PeerError(f"ffmpeg not found; {SETUP_HINT}")
    return [FFMPEG, "-hide_banner", "-nostdin", "-loglevel", "error", "-y"]


def count_frames(path: str | os.PathLike) -> int:
    """Number of video packets (= frames for H.264/MJPG/mp4v) in the first video stream."""
    cmd = [FFPROBE, "-v", "error", "-select_streams", "v:0", "-count_packets",
           "-show_entries", "stream=nb_read_packets", "-of", "csv=p=0", str(path)]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        raise PeerError(f"ffprobe failed on {path}: {p.stderr.strip()}")
    return int(p.stdout.strip().splitlines()[0].strip().rstrip(","))


def probe_fps(path: str | os.PathLike) -> float | None:
    """Average frame rate of the first video stream (avg_frame_rate, else r_frame_rate)."""
    cmd = [FFPROBE, "-v", "error", "-select_streams", "v:0",
           "-show_entries", "stream=avg_frame_rate,r_frame_rate", "-of", "json", str(path)]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        return None
    st = (json.loads(p.stdout).get("streams") or [{}])[0]
    for key in ("avg_frame_rate", "r_frame_rate"):
        num, _, den = str(st.get(key, "0/0")).partition("/")
        try:
            v = float(num) / float(den or 1)
        except (ValueError, ZeroDivisionError):
            continue
        if v > 0:
            return v
    return None


def _x264_args(crf: int, preset: str | None) -> list[str]:
    args = ["-c:v", "libx264", "-crf", str(crf), "-pix_fmt", "yuv420p"]
    if preset:  # None -> libx264's own default preset ("medium")
        args += ["-preset", preset]
    return args


def _finish(out: dict, src, dst) -> dict:
    out["frames"] = count_frames(dst)
    out["input_frames"] = count_frames(src)
    out["fps"] = out["frames"] / out["seconds"] if out["seconds"] > 0 else float("nan")
    return out


# ------------------------------------------------------------------- peers
def run_vidstab_ffmpeg(src, dst, *, detect: str = "shakiness=8:accuracy=15",
                       transform: str = "smoothing=30:optzoom=1", crf: int = 20,
                       preset: str | None = "veryfast", defaults: bool = False,
                       trf: str | os.PathLike | None = None) -> dict:
    """vid.stab via ffmpeg: pass 1 ``vidstabdetect`` (to the null muxer), pass 2
    ``vidstabtransform`` + libx264 (``crf``, ``preset``, yuv420p) into ``dst``.

    ``defaults=True`` ignores ``detect``/``transform`` and uses vid.stab's own
    defaults (``vidstabdetect=result=TRF`` / ``vidstabtransform=input=TRF``,
    i.e. shakiness=5, accuracy=15, stepsize=6, smoothing=10, optzoom=1).
    ``preset=None`` leaves libx264 at its default preset (medium).
    ``trf``: where to keep the transforms file (default: a temp file, removed).

    Returns ``{"seconds", "detect_s", "transform_s", "frames", "input_frames",
    "fps", "frame_offset": 0, "detect", "transform", "crf", "preset"}``.
    """
    src, dst = str(src), str(dst)
    base = _ffmpeg_base()
    tmpdir = None
    if trf is None:
        tmpdir = tempfile.mkdtemp(prefix="vidstab_trf_")
        trf_path = os.path.join(tmpdir, "transforms.trf")
    else:
        trf_path = str(trf)
    # The filter-graph parser treats ':' , '\' and ',' specially in paths.
    trf_arg = trf_path.replace("\\", "/").replace(":", "\\:").replace(",", "\\,")
    if defaults:
        det_f = f"vidstabdetect=result={trf_arg}"
        tr_f = f"vidstabtransform=input={trf_arg}"
    else:
        det_f = f"vidstabdetect={detect}:result={trf_arg}" if detect else f"vidstabdetect=result={trf_arg}"
        tr_f = f"vidstabtransform=input={trf_arg}:{transform}" if transform else f"vidstabtransform=input={trf_arg}"
    os.makedirs(os.path.dirname(os.path.abspath(dst)) or ".", exist_ok=True)
    try:
        detect_s = _run(base + ["-i", src, "-an", "-fps_mode", "passthrough",
                                "-vf", det_f, "-f", "null", "-"], "vidstabdetect")
        transform_s = _run(base + ["-i", src, "-an", "-fps_mode", "passthrough",
                                   "-vf", tr_f, *_x264_args(crf, preset), dst],
                           "vidstabtransform")
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)
    out = {"seconds": detect_s + transform_s, "detect_s": detect_s,
           "transform_s": transform_s, "frame_offset": 0,
           "detect": None if defaults else detect, "transform": None if defaults else transform,
           "defaults": defaults, "crf": crf, "preset": preset or "medium (libx264 default)"}
    return _finish(out, src, dst)


def run_transcode_ffmpeg(src, dst, crf: int = 20, preset: str | None = "veryfast") -> dict:
    """Plain decode + libx264 encode (same settings as the vid.stab pass 2): the
    I/O floor.  Returns ``{"seconds", "frames", "input_frames", "fps",
    "frame_offset": 0, "crf", "preset"}``."""
    src, dst = str(src), str(dst)
    os.makedirs(os.path.dirname(os.path.abspath(dst)) or ".", exist_ok=True)
    secs = _run(_ffmpeg_base() + ["-i", src, "-an", "-fps_mode", "passthrough",
                                  *_x264_args(crf, preset), dst], "transcode")
    out = {"seconds": secs, "frame_offset": 0, "crf": crf,
           "preset": preset or "medium (libx264 default)"}
    return _finish(out, src, dst)


def run_vidstab_python(src, dst, *, smoothing_window: int = 30, kp_method: str = "GFTT",
                       border_type: str = "black", border_size: int | str = 0,
                       output_fourcc: str | None = None, keep_fps: bool = True) -> dict:
    """python vidstab: ``VidStab(kp_method).stabilize(src, dst, smoothing_window=...,
    border_type=...)`` in the peer venv.

    ``dst`` ending in .avi is written MJPG (vidstab's default), .mp4 as mp4v
    (MPEG-4 Part 2); ``output_fourcc`` overrides.  ``keep_fps``: pass the
    source's real average fps to the writer (vidstab itself writes
    ``int(CAP_PROP_FPS)``, e.g. 29 for a 29.97 clip).

    Returns ``{"seconds" (subprocess wall, incl. ~1 s of imports and the
    runner's frame counting), "stabilize_s" (VidStab.stabilize alone),
    "frames", "input_frames", "fps" (= frames / stabilize_s), "frame_offset": 0,
    "frames_dropped_at_end", "fourcc", ...}``.
    Output frame i shows input frame i; the last input frame is not written.
    """
    py = _peer_python()
    if not py.exists():
        raise PeerError(f"peer venv missing at {PEER_VENV}; {SETUP_HINT}")
    src, dst = str(src), str(dst)
    cmd = [str(py), str(RUNNER), src, dst, "--smoothing-window", str(smoothing_window),
           "--kp-method", kp_method, "--border-type", border_type,
           "--border-size", str(border_size), "--no-count"]
    if output_fourcc:
        cmd += ["--fourcc", output_fourcc]
    if keep_fps:
        fps = probe_fps(src)
        if fps:
            cmd += ["--output-fps", repr(fps)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    secs = time.perf_counter() - t0
    if p.returncode != 0:
        tail = "\n".join((p.stderr or "").strip().splitlines()[-15:])
        raise PeerError(f"python vidstab failed (rc={p.returncode}): {' '.join(cmd)}\n{tail}")
    info = json.loads(p.stdout.strip().splitlines()[-1])
    out = {"seconds": secs, **info, "frame_offset": VIDSTAB_PYTHON_FRAME_OFFSET,
           "smoothing_window": smoothing_window, "kp_method": kp_method,
           "border_type": border_type}
    out["frames"] = count_frames(dst)
    out["input_frames"] = count_frames(src)
    out["frames_dropped_at_end"] = out["input_frames"] - out["frames"]
    out["fps"] = out["frames"] / out["stabilize_s"] if out["stabilize_s"] > 0 else float("nan")
    return out


# ----------------------------------------------------------- availability
def peers_available() -> dict[str, bool | str]:
    """Which peers can run here.  Keys: ``vidstab_ffmpeg``, ``transcode_ffmpeg``,
    ``vidstab_python`` (bools) and ``hint`` (a string, empty when all are there)."""
    ff = shutil.which(FFMPEG) is not None
    vs_ff = False
    x264 = False
    if ff:
        try:
            filt = subprocess.run([FFMPEG, "-hide_banner", "-filters"], capture_output=True,
                                  text=True, timeout=30).stdout
            vs_ff = "vidstabdetect" in filt and "vidstabtransform" in filt
            enc = subprocess.run([FFMPEG, "-hide_banner", "-encoders"], capture_output=True,
                                 text=True, timeout=30).stdout
            x264 = "libx264" in enc
        except (OSError, subprocess.SubprocessError):
            pass
    ffprobe = shutil.which(FFPROBE) is not None
    vs_py = False
    py = _peer_python()
    if py.exists() and RUNNER.exists():
        try:
            vs_py = subprocess.run([str(py), "-c", "import vidstab, cv2; assert cv2.__version__[0] == '4'"],
                                   capture_output=True, timeout=120).returncode == 0
        except (OSError, subprocess.SubprocessError):
            pass
    res: dict[str, bool | str] = {
        "vidstab_ffmpeg": bool(vs_ff and x264 and ffprobe),
        "transcode_ffmpeg": bool(ff and x264 and ffprobe),
        "vidstab_python": bool(vs_py and ffprobe),
    }
    missing = [k for k, v in res.items() if not v]
    res["hint"] = f"missing: {', '.join(missing)}; {SETUP_HINT}" if missing else ""
    return res


if __name__ == "__main__":  # quick self-report: python -m benchmarks._peers [SRC]
    print(json.dumps(peers_available(), indent=2))
    if len(sys.argv) > 1:
        s = sys.argv[1]
        o = WORK_DIR / "peers_selftest"
        for name, fn, ext in (("transcode_ffmpeg", run_transcode_ffmpeg, "mp4"),
                              ("vidstab_ffmpeg", run_vidstab_ffmpeg, "mp4"),
                              ("vidstab_python", run_vidstab_python, "avi")):
            r = fn(s, o / f"{Path(s).stem}.{name}.{ext}")
            print(name, json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                                    for k, v in r.items()}))
