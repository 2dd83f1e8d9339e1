"""Run python vidstab (PyPI ``vidstab`` 1.7.4) on one file and report JSON.

Executed by the PEER venv's interpreter (benchmarks/_work/peer-venv), never by
the project's venv; ``benchmarks/_peers.py`` calls it as a subprocess::

    peer-venv/bin/python benchmarks/_vidstab_runner.py SRC DST \
        [--smoothing-window 30] [--kp-method GFTT] [--border-type black] \
        [--fourcc MJPG] [--output-fps 29.97]

The last line on stdout is one JSON object::

    {"stabilize_s": wall seconds of VidStab.stabilize() alone,
     "import_s": seconds to import vidstab (cv2, imutils, matplotlib),
     "input_frames": frames OpenCV decodes from SRC,
     "frames": frames OpenCV decodes back from DST,
     "source_fps_cv2": CAP_PROP_FPS of SRC, "fourcc": ..., "versions": {...}}
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _count_frames(cv2, path: str) -> int:
    cap = cv2.VideoCapture(path)
    n = 0
    try:
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--smoothing-window", type=int, default=30)
    ap.add_argument("--kp-method", default="GFTT")
    ap.add_argument("--border-type", default="black")
    ap.add_argument("--border-size", default="0",
                    help="int, or 'auto' (vidstab then makes an extra pass)")
    ap.add_argument("--fourcc", default=None,
                    help="OpenCV VideoWriter FourCC; default MJPG for .avi, mp4v for .mp4")
    ap.add_argument("--output-fps", type=float, default=None,
                    help="fps written into DST; vidstab's own default is int(CAP_PROP_FPS)")
    ap.add_argument("--no-count", action="store_true",
                    help="skip decoding SRC/DST again to count frames")
    a = ap.parse_args(argv)

    t0 = time.perf_counter()
    import cv2  # noqa: E402
    import numpy  # noqa: E402
    from vidstab import VidStab  # noqa: E402
    import importlib.metadata as md
    import_s = time.perf_counter() - t0
    # vidstab ends stabilize() with cv2.destroyAllWindows(), which raises
    # cv2.error ("The function is not implemented") on opencv-python-headless,
    # after the writer was released.  No windows are ever opened here.
    cv2.destroyAllWindows = lambda *a, **k: None

    fourcc = a.fourcc
    if fourcc is None:
        fourcc = "mp4v" if a.dst.lower().endswith((".mp4", ".m4v", ".mov")) else "MJPG"
    border_size: int | str = a.border_size if a.border_size == "auto" else int(a.border_size)

    cap = cv2.VideoCapture(a.src)
    src_fps = float(cap.get(cv2.CAP_PROP_FPS))
    cap.release()

    os.makedirs(os.path.dirname(os.path.abspath(a.dst)), exist_ok=True)
    stab = VidStab(kp_method=a.kp_method)
    t0 = time.perf_counter()
    stab.stabilize(input_path=a.src, output_path=a.dst,
                   smoothing_window=a.smoothing_window,
                   border_type=a.border_type, border_size=border_size,
                   show_progress=False, output_fourcc=fourcc,
                   output_fps=a.output_fps)
    stabilize_s = time.perf_counter() - t0

    out = {
        "stabilize_s": stabilize_s,
        "import_s": import_s,
        "source_fps_cv2": src_fps,
        "output_fps": a.output_fps if a.output_fps is not None else int(src_fps),
        "fourcc": fourcc,
        "n_transforms": int(len(stab.transforms)) if stab.transforms is not None else None,
        "versions": {"vidstab": md.version("vidstab"), "opencv": cv2.__version__,
                     "numpy": numpy.__version__},
    }
    if not a.no_count:
        out["input_frames"] = _count_frames(cv2, a.src)
        out["frames"] = _count_frames(cv2, a.dst)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
