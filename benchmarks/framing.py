"""The frame users see: borders, zoom, smoothness and sharpness of steadyframe's
configurations and of vid.stab, measured on the output videos.

    .venv/bin/python -m benchmarks framing --quick      # 2 synthetic clips, 1 real clip, 120 frames
    .venv/bin/python -m benchmarks framing              # 5 synthetic clips x 240 frames, real clips cut to 200
    .venv/bin/python -m benchmarks framing --configs "default;border=crop;border=adaptive,max_zoom=1.3"
    .venv/bin/python -m benchmarks framing --vidstab "optzoom=1;optzoom=2;optzoom=1:smoothing=30"

Stabilizers, each run as one command whose wall time gives its fps:

* steadyframe, once per configuration of ``--configs``: a ``;``-separated
  list whose items are ``default`` (the default settings) or comma-separated
  flat options (``border=crop``, ``smoother=gaussian,radius=30``, any option
  ``steadyframe stabilize`` takes).  Each runs ``steadyframe.stabilize(src,
  dst, **options)`` in a fresh interpreter (imports included in the time).
  Default list: the defaults, then ``border=fit``, ``border=fill`` and
  ``border=crop`` where those border policies exist.
* vid.stab through FFmpeg, once per item of ``--vidstab`` (``;``-separated
  ``vidstabtransform`` options, default ``optzoom=1;optzoom=2``):
  ``vidstabdetect`` at vid.stab's defaults (``--vidstab-detect`` to change),
  then ``vidstabtransform`` with those options and ``crop=black`` (unless the
  item sets ``crop``: vid.stab's own default, ``keep``, paints the previous
  frame into uncovered areas, which no detector can tell from picture),
  libx264 at steadyframe's default crf and preset.  Needs FFmpeg with
  libvidstab (``bash benchmarks/setup_peers.sh``); skipped with a note when
  it is missing.
* ``input``: the clip itself, the reference for roughness and the false-alarm
  check of the border detector;
* ``transcode``: a plain FFmpeg transcode at the same crf and preset, the
  sharpness that compression alone leaves (where FFmpeg is installed).

Clips: synthetic (``steadyframe.bench.synthesize``, 640x360, every jitter kind
with intended paths that pan, zoom and rotate; input libx264 crf 18; ideal
clip lossless) and every ``.mp4`` in the shared folder of real clips (skipped
when absent), cut to the first ``--max-frames`` frames (re-encoded libx264
crf 16, cached under ``benchmarks/_work/framing``).

Measured on every output, frame ``i`` against input frame ``i``:

* residual jitter (synthetic only): the high-frequency misalignment of each
  output frame against its ideal frame, ``steadyframe.bench.jitter.path_jitter``
  of ``correction[i] @ shake[i]`` (the clip's known shake, ideal -> input,
  then input -> output: steadyframe's own corrections, or vid.stab's fitted
  similarities, see zoom below), output px.  ``--image-jitter`` adds
  ``steadyframe.bench.residual_jitter_files`` (each output frame registered
  to its ideal frame by ECC), which is slow and, on zoomed outputs, can lock
  onto wrong alignments;
* roughness: ``steadyframe.metrics.OutputMotion`` on the output's luma (phase
  correlation at low resolution, flat borders trimmed), RMS second difference
  of the frame-centre track, output px/frame^2;
* border: the share of frames with output pixels that no pixel of the same
  input frame lands on, whatever fills them (black, a replicated edge,
  pixels of other frames), and the mean and max share of the picture they
  take: exact from steadyframe's own corrections; for vid.stab from a
  similarity fit of each output frame to its input frame (Lucas-Kanade
  tracking from the previous fit, SIFT matching when that fails, RANSAC
  ``cv2.estimateAffinePartial2D``).  A frame counts when more than one pixel
  row's worth (in area) along its longer side is border;
* black fill detected, a cross-check: ``steadyframe.metrics.BorderTracker``
  on the decoded output (dark, flat, edge-connected, border-shaped fill with
  a stable level; frames shrunk to at most 960 px first), the share of frames
  with any detected fill pixel.  The ``input`` rows are its false alarms on
  dark scenery at the frame edge; it misses slivers a few pixels wide and
  vid.stab's ``crop=black`` border, which fades the picture into dark grey;
* zoom: steadyframe's from its run summary (``mean_zoom``, ``max_zoom``);
  vid.stab's is the scale of the fitted similarity (mean and max over the
  frames).  The fit is checked on every steadyframe output against the run's
  own corrections (scale, uncovered share, residual jitter); the check is
  printed (``--no-fit-check`` skips it);
* sharpness: Laplacian variance of the central 60 % (each side) of the
  output's luma over that of the input's same region, summed over frames
  (below 1: softer; compression alone costs a little);
* fps: output frames / wall seconds of the whole command.

Stabilizer runs are sequential (timings); the measurements run afterwards in
``--jobs`` processes.  ``--out FILE`` also writes the report and FILE.json.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import _common as C
from . import _peers

#: Synthetic clips of the full run: (jitter, path, intensity) -- every jitter
#: kind, every intended path.
SYNTH = [("handheld", "static", "high"), ("vibration", "pan", "medium"), ("impacts", "zoom", "high"),
         ("handheld", "rotate", "medium"), ("handheld", "pan", "high")]
QUICK_SYNTH = [("handheld", "pan", "high"), ("vibration", "rotate", "medium")]
#: Real clip of ``--quick`` (the first clip of the folder when it is absent).
QUICK_REAL = "handheld_walk_forest_trail_640x360.mp4"
VIDSTAB = "optzoom=1;optzoom=2"
#: Central share of each side measured for sharpness.
INNER = 0.6
#: Longest side at which output frames are registered to their input frames.
FIT_SIDE = 640
#: Longest side at which border fill is detected (larger frames are shrunk first).
DETECT_SIDE = 960
#: Fewest RANSAC inliers of a similarity fit.
MIN_INLIERS = 20
#: A frame counts as bordered when more than this many pixel rows along its longer side
#: (in area) map outside the input: thinner slivers are round-off of a correction that just touches
#: the frame edge, or the error of a fit (about 0.1 px on textured footage, more on blank walls).
UNCOVERED_ROWS = 1.0

CUT_DIR = C.WORK_DIR / "framing"


# ------------------------------------------------------------------ configurations
def default_configs() -> str:
    """``default``, then ``border=adaptive``, ``border=fit,zoom_cost=1`` (less zoom), ``border=fill`` and
    ``border=crop`` where those policies are registered."""
    from steadyframe.render import BORDERS

    names = set(BORDERS.names())
    extra = {"adaptive": "border=adaptive", "fit": "border=fit,zoom_cost=1", "fill": "border=fill", "crop": "border=crop"}
    return ";".join(["default"] + [v for k, v in extra.items() if k in names])


def parse_configs(text: str) -> list[tuple[str, dict]]:
    """``"default;border=crop;smoother=l1,radius=30"`` -> ``[(label, flat options), ...]``.

    Each item is ``default`` (no options) or comma-separated ``option=value``
    pairs; values are parsed as numbers/booleans where they look like one.
    Every item is validated with ``steadyframe.config.build_config``
    (OptionError, one line, for an unknown option or value).
    """
    from steadyframe.config import build_config
    from steadyframe.types import OptionError

    out = []
    for item in (s.strip() for s in text.split(";")):
        if not item:
            continue
        opts: dict = {}
        if item != "default":
            for part in item.split(","):
                k, sep, v = part.partition("=")
                if not sep or not k.strip():
                    raise OptionError(f"configuration {item!r}: {part!r} is not option=value")
                opts[k.strip()] = C.parse_value(v.strip())
        build_config(**opts)
        out.append((item, opts))
    if not out:
        raise OptionError("no steadyframe configuration given")
    return out


def parse_vidstab(text: str) -> list[tuple[str, str]]:
    """``"optzoom=1;optzoom=2"`` -> ``[(label, vidstabtransform options), ...]``; ``crop=black`` is
    added to an item that does not set ``crop``."""
    out = []
    for item in (s.strip() for s in text.split(";")):
        if not item:
            continue
        keys = {p.partition("=")[0].strip() for p in item.split(":")}
        out.append((f"vid.stab {item}", item if "crop" in keys else f"{item}:crop=black"))
    return out


# ------------------------------------------------------------------ clips
def cut_clip(src: Path, max_frames: int, cache: Path = CUT_DIR) -> Path:
    """The first ``max_frames`` frames of ``src`` as an H.264 file (crf 16), cached by name and length."""
    from steadyframe.io import VideoSink, open_source, probe

    info = probe(src)
    if info.frame_count is not None and info.frame_count <= max_frames:
        return Path(src)
    dst = Path(cache) / f"{Path(src).stem}-{max_frames}f.mp4"
    if dst.exists():
        return dst
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open_source(src) as source, VideoSink(dst, width=info.width, height=info.height, fps=info.fps,
                                               crf=16, preset="veryfast") as sink:
        for n, fr in enumerate(source):
            if n >= max_frames:
                break
            sink.write(fr.image)
    return dst


# ------------------------------------------------------------------ stabilizers
_CHILD = r"""
import json, sys
from steadyframe.api import stabilize
r = stabilize(sys.argv[1], sys.argv[2], **json.loads(sys.argv[3]))
print(json.dumps({"summary": r.summary, "correction": r.plan.correction.reshape(-1, 9).tolist()}, default=str))
"""


def run_steadyframe(src, dst, options: dict) -> dict:
    """``steadyframe.stabilize(src, dst, **options)`` in a fresh interpreter.

    Returns ``{"seconds" (wall time of the whole command), "summary" (the run's
    summary), "correction" ((N, 3, 3) array: input frame i -> output frame i),
    "size" ((w, h))}``.  Raises ``_peers.PeerError`` with the tail of stderr
    when the run fails.
    """
    import numpy as np

    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CHILD, str(src), str(dst), json.dumps(options)],
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(C.REPO))
    secs = time.perf_counter() - t0
    if p.returncode != 0:
        tail = "\n".join(p.stderr.strip().splitlines()[-6:])
        raise _peers.PeerError(f"steadyframe failed (rc={p.returncode}) with {options}: {tail}")
    info = json.loads(p.stdout.strip().splitlines()[-1])
    from steadyframe.io import probe

    pr = probe(dst)
    return {"seconds": secs, "summary": info["summary"],
            "correction": np.asarray(info["correction"], np.float64).reshape(-1, 3, 3),
            "size": (pr.width, pr.height), "frames": pr.frame_count}


def run_vidstab(src, dst, transform: str, detect: str = "", *, crf: int, preset: str) -> dict:
    """vid.stab via FFmpeg: ``vidstabdetect`` (``detect`` options; vid.stab's defaults when empty), then
    ``vidstabtransform`` with ``transform``.  Returns ``{"seconds", "frames", ...}`` (see ``_peers``)."""
    return _peers.run_vidstab_ffmpeg(src, dst, detect=detect, transform=transform, crf=crf, preset=preset)


# ------------------------------------------------------------------ geometry of a run
def _clip_to_rect(poly, w: float, h: float):
    """Sutherland-Hodgman: the part of the polygon ``poly`` ((K, 2) vertices) inside
    ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``."""
    for axis, bound, keep_below in ((0, -0.5, False), (0, w - 0.5, True), (1, -0.5, False), (1, h - 0.5, True)):
        out = []
        n = len(poly)
        for k in range(n):
            a, b = poly[k], poly[(k + 1) % n]
            ina = (a[axis] <= bound) if keep_below else (a[axis] >= bound)
            inb = (b[axis] <= bound) if keep_below else (b[axis] >= bound)
            if ina:
                out.append(a)
            if ina != inb:
                t = (bound - a[axis]) / (b[axis] - a[axis])
                out.append(a + t * (b - a))
        poly = out
        if not poly:
            break
    return poly


def _area(poly) -> float:
    if len(poly) < 3:
        return 0.0
    x = [p[0] for p in poly]
    y = [p[1] for p in poly]
    return 0.5 * abs(sum(x[k] * y[(k + 1) % len(x)] - x[(k + 1) % len(x)] * y[k] for k in range(len(x))))


def uncovered_fractions(corrections, size: tuple[int, int]):
    """Per frame, the share of the output rectangle that ``corrections[i]`` (input -> output) does not
    cover with the input frame: the part some fill (black, replicated edge, other frames) has to paint.

    Exact for affine and projective corrections that keep the frame in front
    of the camera (the input rectangle's image, clipped to the output
    rectangle, in float64); 1 for a correction that does not.
    """
    import numpy as np

    W = np.asarray(corrections, np.float64).reshape(-1, 3, 3)
    w, h = size
    corners = np.array([[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]])
    out = np.ones(len(W))
    for i, M in enumerate(W):
        q = corners @ M.T
        if not np.all(np.isfinite(q)) or np.any(q[:, 2] <= 0):
            continue
        quad = list(q[:, :2] / q[:, 2:3])
        out[i] = max(0.0, 1.0 - _area(_clip_to_rect(quad, w, h)) / (w * h))
    return out


def correction_scales(corrections):
    """Per frame, the linear scale ``sqrt(|det A|)`` of a correction (A its 2x2 part, normalised)."""
    from steadyframe.warp import linear_scale

    return linear_scale(corrections)


# ------------------------------------------------------------------ measuring an output
def _gray(img):
    import cv2

    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def _inner(gray):
    h, w = gray.shape
    my, mx = int(round(h * (1 - INNER) / 2)), int(round(w * (1 - INNER) / 2))
    return gray[my:h - my, mx:w - mx]


def _laplacian_var(gray) -> float:
    import cv2

    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def _shrink(img, f: float, interp):
    import cv2

    if f >= 1.0:
        return img
    h, w = img.shape[:2]
    return cv2.resize(img, (max(16, int(round(w * f))), max(16, int(round(h * f)))), interpolation=interp)


class SimilarityFit:
    """The similarity mapping each input frame onto its output frame, for outputs whose corrections are unknown.

    Frames are shrunk to at most :data:`FIT_SIDE` px on the longer side.  Each
    frame starts from the previous fit (the identity for the first frame and
    after a failed fit): the input is warped by it, corners of the warped
    input (inside the output's picture) are tracked into the output by
    pyramidal Lucas-Kanade with a forward-backward check, and the residual
    similarity is composed with the starting one.  When that fails the frames
    are matched with SIFT (Lowe ratio 0.75).
    Fits are ``cv2.estimateAffinePartial2D`` with RANSAC (1.5 px at the shrunk
    size) and its Levenberg-Marquardt refinement, and need
    :data:`MIN_INLIERS` inliers.  Call :meth:`fit` in frame order.
    """

    def __init__(self):
        import cv2

        self._sift = cv2.SIFT_create(nfeatures=1500)
        self._bf = cv2.BFMatcher(cv2.NORM_L2)
        self._prev = None  # 3x3, at the shrunk size

    def fit(self, src_gray, out_gray, out_valid=None):
        """3x3 similarity, full-resolution input px -> output px, or None when the frames do not match."""
        import cv2
        import numpy as np

        h, w = src_gray.shape
        f = min(1.0, FIT_SIDE / max(h, w))
        a = _shrink(src_gray, f, cv2.INTER_AREA)
        b = _shrink(out_gray, f, cv2.INTER_AREA)
        if out_valid is None or np.all(out_valid):
            mask = np.full(b.shape, 255, np.uint8)
        else:
            mask = _shrink(out_valid.astype(np.uint8) * 255, f, cv2.INTER_NEAREST)
            mask = cv2.erode(mask, np.ones((9, 9), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=255)
        M = self._track(a, b, mask, np.eye(3) if self._prev is None else self._prev)
        if M is None:
            M = self._match(a, b, mask)
        self._prev = M
        if M is None:
            return None
        S = np.diag([a.shape[1] / w, a.shape[0] / h, 1.0])
        return np.linalg.inv(S) @ M @ S

    @staticmethod
    def _similarity(pa, pb):
        import cv2
        import numpy as np

        if len(pa) < MIN_INLIERS:
            return None
        M, inl = cv2.estimateAffinePartial2D(pa, pb, method=cv2.RANSAC, ransacReprojThreshold=1.5,
                                             maxIters=4000, confidence=0.999, refineIters=20)
        if M is None or inl is None or int(inl.sum()) < MIN_INLIERS:
            return None
        return np.vstack([M, [0.0, 0.0, 1.0]])

    def _match(self, a, b, mask):
        import numpy as np

        ka, da = self._sift.detectAndCompute(a, None)
        kb, db = self._sift.detectAndCompute(b, mask)
        if da is None or db is None or len(ka) < MIN_INLIERS or len(kb) < MIN_INLIERS:
            return None
        good = [m[0] for m in self._bf.knnMatch(da, db, k=2)
                if len(m) == 2 and m[0].distance < 0.75 * m[1].distance]
        pa = np.float32([ka[m.queryIdx].pt for m in good]).reshape(-1, 2)
        pb = np.float32([kb[m.trainIdx].pt for m in good]).reshape(-1, 2)
        return self._similarity(pa, pb)

    def _track(self, a, b, mask, prev):
        import cv2
        import numpy as np

        size = (b.shape[1], b.shape[0])
        warped = cv2.warpAffine(a, prev[:2], size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        cover = cv2.warpAffine(np.full(a.shape, 255, np.uint8), prev[:2], size, flags=cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT)
        cover = cv2.erode(cover, np.ones((9, 9), np.uint8))
        p0 = cv2.goodFeaturesToTrack(warped, 400, 0.01, 7, mask=cover & mask)
        if p0 is None or len(p0) < MIN_INLIERS:
            return None
        lk = dict(winSize=(21, 21), maxLevel=3,
                  criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        p1, st, _ = cv2.calcOpticalFlowPyrLK(warped, b, p0, None, **lk)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(b, warped, p1, None, **lk)
        ok = (st.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm((back - p0).reshape(-1, 2), axis=1) < 0.5)
        R = self._similarity(p0.reshape(-1, 2)[ok], p1.reshape(-1, 2)[ok])
        return None if R is None else R @ prev


def measure_output(out_path, src_path, *, fit: bool = True) -> dict:
    """What a viewer of ``out_path`` sees, frame ``i`` against input frame ``i`` of ``src_path``.

    Returns ``{"frames", "roughness_px", "hf_jitter_px", "failed_pairs"} (OutputMotion)``
    plus ``"border_frames"`` (share of frames with detected border fill),
    ``"border_mean"``, ``"border_max"`` (share of the picture),
    ``"sharpness_ratio"`` (inner-region Laplacian variance, output over input)
    and, with ``fit``, the :class:`SimilarityFit` of every frame:
    ``"fit_scale"`` (list of scales), ``"fit_uncovered"`` (list of uncovered
    shares of the frame, :func:`uncovered_fractions` of the fit) and
    ``"fit_failed"`` (frames without a fit), ``"fits"`` ((N, 3, 3), NaN where
    the fit failed).  Border fill is detected on frames shrunk to at most
    :data:`DETECT_SIDE` px on the longer side.  Streams both videos; the first
    ``min`` frames are compared.
    """
    import cv2
    import numpy as np
    from steadyframe.io import open_source
    from steadyframe.metrics import BorderTracker, OutputMotion

    motion, tracker = OutputMotion(), BorderTracker()
    fitter = SimilarityFit() if fit else None
    borders, sharp_out, sharp_in, fits = [], 0.0, 0.0, []
    failed = 0
    size = None
    with open_source(out_path) as so, open_source(src_path) as si:
        for fo, fi in zip(so, si):
            img = fo.image
            go, gi = _gray(img), _gray(fi.image)
            if go.shape != gi.shape:
                raise ValueError(f"{out_path} is {go.shape[1]}x{go.shape[0]}, its input {gi.shape[1]}x{gi.shape[0]}")
            size = (go.shape[1], go.shape[0])
            small = _shrink(img, min(1.0, DETECT_SIDE / max(img.shape[:2])), cv2.INTER_AREA)
            valid = tracker.push(small)
            borders.append(1.0 - float(np.count_nonzero(valid)) / valid.size)
            if valid.shape != go.shape:
                valid = cv2.resize(valid.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
            motion.push(go)
            sharp_out += _laplacian_var(_inner(go))
            sharp_in += _laplacian_var(_inner(gi))
            if fitter is not None:
                M = fitter.fit(gi, go, valid)
                if M is None:
                    failed += 1
                    M = np.full((3, 3), np.nan)
                fits.append(M)
    b = np.asarray(borders)
    res = motion.summary()
    res.update({"border_frames": float(np.mean(b > 0)) if len(b) else float("nan"),
                "border_mean": float(b.mean()) if len(b) else float("nan"),
                "border_max": float(b.max()) if len(b) else float("nan"),
                "sharpness_ratio": sharp_out / sharp_in if sharp_in > 0 else float("nan")})
    if fitter is not None:
        ok = [M for M in fits if np.all(np.isfinite(M))]
        res["fit_scale"] = correction_scales(ok).tolist() if ok else []
        res["fit_uncovered"] = uncovered_fractions(ok, size).tolist() if ok else []
        res["fit_failed"] = failed
        res["fits"] = np.asarray(fits).reshape(-1, 3, 3)
    return res


def residual_jitter(out_path, ideal_path) -> float:
    """Residual high-frequency jitter of ``out_path`` against the ideal clip, px
    (``steadyframe.bench.residual_jitter_files`` at its defaults)."""
    from steadyframe.bench import residual_jitter_files

    return float(residual_jitter_files(out_path, ideal_path).rms_px)


def _measure_task(args) -> dict:
    out, src, ideal, fit = args
    m = measure_output(out, src, fit=fit)
    m["image_jitter_px"] = residual_jitter(out, ideal) if ideal else None
    return m


def truth_jitter(truth_path):
    """(N, 3, 3) shake of a synthetic clip: ideal frame i -> shaky frame i (its ``truth.json``)."""
    import numpy as np

    return np.asarray(json.loads(Path(truth_path).read_text())["jitter"], np.float64).reshape(-1, 3, 3)


def output_jitter(corrections, shake, size: tuple[int, int]) -> float:
    """Residual high-frequency jitter of an output, px: ``steadyframe.bench.path_jitter`` of
    ``corrections[i] @ shake[i]`` (ideal frame i -> output frame i) over the frames both cover;
    frames whose correction is unknown (NaN) are left out."""
    import numpy as np
    from steadyframe.bench.jitter import path_jitter

    F = np.asarray(corrections, np.float64).reshape(-1, 3, 3)
    J = np.asarray(shake, np.float64).reshape(-1, 3, 3)
    n = min(len(F), len(J))
    return float(path_jitter(F[:n] @ J[:n], size))


def uncovered_share(fractions, size: tuple[int, int]) -> tuple[float, float, float]:
    """``(share of frames uncovered, mean and max uncovered share of the frame)`` from per-frame
    uncovered fractions; a frame counts when more than :data:`UNCOVERED_ROWS` rows along its longer
    side (in area) are uncovered."""
    import numpy as np

    u = np.asarray(fractions, np.float64)
    if not len(u):
        return float("nan"), float("nan"), float("nan")
    w, h = size
    tol = UNCOVERED_ROWS * max(w, h) / (w * h)
    return float(np.mean(u > tol)), float(u.mean()), float(u.max())


def plan_figures(run: dict) -> dict:
    """Border and scale figures of a steadyframe run from its own corrections:
    ``{"uncovered_frames", "uncovered_mean", "uncovered_max", "scale_mean", "scale_max"}``."""
    import numpy as np

    s = correction_scales(run["correction"])
    uf, um, ux = uncovered_share(uncovered_fractions(run["correction"], run["size"]), run["size"])
    return {"uncovered_frames": uf, "uncovered_mean": um, "uncovered_max": ux,
            "scale_mean": float(s.mean()) if len(s) else float("nan"),
            "scale_max": float(s.max()) if len(s) else float("nan")}


def fit_figures(measure: dict, size: tuple[int, int]) -> dict:
    """The same figures as :func:`plan_figures`, from the similarity fits of :func:`measure_output`."""
    sc = measure.get("fit_scale") or []
    uf, um, ux = uncovered_share(measure.get("fit_uncovered") or [], size)
    return {"uncovered_frames": uf, "uncovered_mean": um, "uncovered_max": ux,
            "scale_mean": sum(sc) / len(sc) if sc else float("nan"), "scale_max": max(sc) if sc else float("nan")}


# ------------------------------------------------------------------ report
def _pct(x):
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def _mean(xs):
    v = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return sum(v) / len(v) if v else float("nan")


HEADERS = ["clip", "stabilizer", "residual jitter px", "image-registered jitter px", "roughness px/f²",
           "border frames %", "mean border %", "max border %", "black fill detected in frames %", "mean zoom",
           "max zoom", "zoom, border from", "sharpness out/in", "fps"]


def _source(r: dict) -> str | None:
    """``run``, ``fit`` or ``fit (k/N frames)`` when some frames could not be fitted."""
    m = r.get("measure") or {}
    if r.get("source") == "fit" and m.get("fit_failed"):
        return f"fit ({m['frames'] - m['fit_failed']}/{m['frames']} frames)"
    return r.get("source")


def _row(clip: str, label: str, r: dict) -> list:
    m = r.get("measure") or {}
    return [clip, label, r.get("jitter_px"), m.get("image_jitter_px"), m.get("roughness_px"),
            _pct(r.get("uncovered_frames")), _pct(r.get("uncovered_mean")), _pct(r.get("uncovered_max")),
            _pct(m.get("border_frames")), r.get("zoom_mean"), r.get("zoom_max"), _source(r),
            m.get("sharpness_ratio"), r.get("fps")]


def _summary_rows(clips: list, labels: list[str]) -> list:
    rows = []
    for label in labels:
        rs = [c["runs"][label] for c in clips if c["runs"].get(label, {}).get("measure")]
        if not rs:
            continue
        ms = [r["measure"] for r in rs]
        rows.append([label, len(rs), _mean(r.get("jitter_px") for r in rs), _mean(m["roughness_px"] for m in ms),
                     f"{sum(1 for r in rs if (r.get('uncovered_frames') or 0) > 0)}/{len(rs)}",
                     _pct(_mean(r.get("uncovered_frames") for r in rs)),
                     _pct(_mean(r.get("uncovered_mean") for r in rs)), _pct(_mean(m["border_frames"] for m in ms)),
                     _mean(r.get("zoom_mean") for r in rs), max((r.get("zoom_max") or float("nan")) for r in rs),
                     _mean(m["sharpness_ratio"] for m in ms), _mean(r.get("fps") for r in rs)])
    return rows


def _targets(clips: list, sf_label: str, vs_label: str) -> str | None:
    """The bar for the default: nothing uncovered, zoom <= vid.stab optzoom=1's, lower roughness."""
    pairs = [(c["runs"][sf_label], c["runs"][vs_label]) for c in clips
             if c["runs"].get(sf_label, {}).get("measure") and c["runs"].get(vs_label, {}).get("measure")]
    if not pairs:
        return None
    n = len(pairs)
    clean = sum(1 for a, _ in pairs if a.get("uncovered_frames") == 0)
    zoom = sum(1 for a, b in pairs if (a.get("zoom_mean") or 1) <= (b.get("zoom_mean") or float("inf")))
    rough = sum(1 for a, b in pairs if a["measure"]["roughness_px"] < b["measure"]["roughness_px"])
    return (f"`{sf_label}` against `{vs_label}` on {n} clips: no border frame on {clean}/{n}; "
            f"mean zoom no larger on {zoom}/{n}; lower roughness on {rough}/{n}.")


def _fill_targets(clips: list, fill_label: str, base_label: str) -> str | None:
    """The bar for full-frame fill: zoom 1, no more black detected than in the input, jitter within
    10 % of the cropped default's."""
    rows = [(c["runs"]["input"], c["runs"][fill_label], c["runs"].get(base_label, {})) for c in clips
            if c["runs"].get(fill_label, {}).get("measure") and c["runs"].get("input", {}).get("measure")]
    if not rows:
        return None
    n = len(rows)
    zoom = sum(1 for _, f, _ in rows if (f.get("zoom_max") or 1.0) <= 1.0005)
    black = sum(1 for i, f, _ in rows if f["measure"]["border_frames"] <= i["measure"]["border_frames"])
    js = [(f.get("jitter_px"), b.get("jitter_px")) for _, f, b in rows]
    js = [(a, b) for a, b in js if a is not None and b is not None]
    line = (f"`{fill_label}` on {n} clips: zoom 1 on {zoom}/{n}; no more frames with black fill detected than in "
            f"the input on {black}/{n}")
    if js:
        line += (f"; residual jitter within 10 % of `{base_label}`'s on "
                 f"{sum(1 for a, b in js if a <= 1.1 * b)}/{len(js)}")
    return line + "."


def report(clips: list, labels: list[str], *, argv, notes: list[str], borders: str,
           image_jitter: bool = False) -> str:
    """The Markdown report: a table and a summary per clip group, then the check of the fits."""
    out = ["## Framing: borders, zoom, roughness and sharpness of the output\n", C.environment(),
           f"\nCommand: `{C.command(__name__, argv)}`\n",
           f"Border policies available in this steadyframe: {borders}.\n"]
    out += [f"> {n}\n" for n in notes]
    for group, synthetic in (("synthetic", True), ("real", False)):
        cs = [c for c in clips if c["synthetic"] == synthetic]
        if not cs:
            continue
        drop = ([] if synthetic else [2]) + ([] if synthetic and image_jitter else [3])
        cut = (lambda row, drop=drop: [x for i, x in enumerate(row) if i not in drop])
        out.append(f"### {group.capitalize()} clips\n")
        rows = [_row(c["name"], label, c["runs"][label]) if c["runs"][label].get("measure")
                else [c["name"], label, "failed: " + c["runs"][label].get("error", "?")] + [None] * 12
                for c in cs for label in labels if label in c["runs"]]
        out.append(C.table(cut(HEADERS), [cut(r) for r in rows], digits=3))
        for c in cs:
            for label, r in c["runs"].items():
                m = r.get("measure") or {}
                if m.get("frames", 0) > 1 and m.get("failed_pairs", 0) > 0.1 * (m["frames"] - 1):
                    out.append(f"\n{c['name']} / {label}: {m['failed_pairs']} of {m['frames'] - 1} frame pairs "
                               "could not be registered on the output (too little texture); they count as no "
                               "motion, so its roughness is a lower bound.")
        out.append(f"\n#### Summary over the {group} clips\n")
        sh = ["stabilizer", "clips", "mean residual jitter px", "mean roughness px/f²", "clips with border frames",
              "mean border frames %", "mean border %", "black fill detected in frames %", "mean zoom", "max zoom",
              "sharpness out/in", "mean fps"]
        srows = _summary_rows(cs, [lab for lab in labels if lab not in ("input", "transcode")])
        sdrop = [] if synthetic else [2]
        out.append(C.table([x for i, x in enumerate(sh) if i not in sdrop],
                           [[x for i, x in enumerate(r) if i not in sdrop] for r in srows], digits=3))
        vs = next((lab for lab in labels if lab.startswith("vid.stab optzoom=1")), None)
        for own in ["default"] + [lab for lab in labels if lab.startswith("border=fit")]:
            line = _targets(cs, own, vs) if own in labels and vs else None
            if line:
                out.append("\n" + line)
        fill = next((lab for lab in labels if lab.startswith("border=fill")), None)
        line = _fill_targets(cs, fill, "default") if fill else None
        if line:
            out.append("\n" + line)
        out.append("")
    checks = [(c["name"], label, r) for c in clips for label, r in c["runs"].items()
              if r.get("plan") and r.get("measure", {}).get("fit_scale") is not None]
    if checks:
        out.append("### Check of the similarity fit on steadyframe's outputs (zoom and coverage known)\n")
        rows = []
        for name, label, r in checks:
            p, f = r["plan"], r["fit"]
            err = 100 * abs(f["scale_mean"] - p["scale_mean"]) / p["scale_mean"]
            n_fit = len(r["measure"]["fit_scale"])
            rows.append([name, label, r["summary_zoom"], p["scale_mean"], f["scale_mean"], f"{err:.3f}",
                         _pct(p["uncovered_frames"]), _pct(f["uncovered_frames"]), _pct(p["uncovered_mean"]),
                         _pct(f["uncovered_mean"]), r.get("jitter_px"), r.get("fit_jitter_px"),
                         f"{n_fit}/{n_fit + r['measure']['fit_failed']}"])
        out.append(C.table(["clip", "run", "summary mean zoom", "corrections' mean scale", "fitted mean scale",
                            "scale error %", "border frames % (corrections)", "border frames % (fit)",
                            "mean border % (corrections)", "mean border % (fit)",
                            "residual jitter px (corrections)", "residual jitter px (fit)", "frames fitted"],
                           rows, digits=4))
        out.append("")
    out.append("Residual jitter: high-frequency misalignment against the ideal clip, from the clip's known shake "
               "and each output frame's correction (`run`) or fit (`fit`), in output pixels. Roughness: measured "
               "on the output frames, in output pixels per frame². Border: output pixels that no pixel of the "
               "same input frame lands on, whatever fills them (black, a replicated edge, other frames); a frame "
               f"counts when more than {UNCOVERED_ROWS:g} pixel row's worth along its longer side is border. Black "
               "fill detected: `steadyframe.metrics.BorderTracker` on the decoded output, a cross-check only (the "
               "`input` rows are its false alarms on dark scenery; it misses thin slivers and vid.stab's "
               "`crop=black` border, which fades the picture into dark grey). Zoom and border: `run` = "
               "steadyframe's own summary and corrections, `fit` = a similarity fit of each output frame to its "
               "input frame. Sharpness: Laplacian variance of the central 60 % of the output over the input's. "
               "fps: output frames / wall time of the whole command.")
    return "\n".join(out)


# ------------------------------------------------------------------ main
def _synth_list(text: str | None, quick: bool) -> list[tuple[str, str, str]]:
    if not text:
        return QUICK_SYNTH if quick else SYNTH
    if text.strip() == "none":
        return []
    out = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        parts = item.split("-")
        if len(parts) not in (2, 3):
            raise ValueError(f"--synthetic: {item!r} is not JITTER-PATH[-INTENSITY]")
        out.append((parts[0], parts[1], parts[2] if len(parts) == 3 else "medium"))
    return out


def main(argv=None) -> int:
    ap = C.parser(__name__, __doc__)
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 2 synthetic clips, 1 real clip, 120 frames")
    ap.add_argument("--configs", default=None, metavar="CONF;CONF",
                    help="steadyframe configurations: ';'-separated, each 'default' or opt=val[,opt=val] "
                         "(default: default, then border=fit, border=fill and border=crop where they exist)")
    ap.add_argument("--vidstab", default=VIDSTAB, metavar="OPTS;OPTS",
                    help=f"vidstabtransform options per vid.stab run, ';'-separated (default {VIDSTAB!r}; "
                         "crop=black unless given; empty: no vid.stab)")
    ap.add_argument("--vidstab-detect", default="", metavar="OPTS",
                    help="vidstabdetect options (default: vid.stab's defaults)")
    ap.add_argument("--frames", type=int, default=240, help="frames per synthetic clip (default 240)")
    ap.add_argument("--max-frames", type=int, default=200,
                    help="real clips are cut to their first N frames (default 200)")
    ap.add_argument("--synthetic", default=None, metavar="J-P[-I],...",
                    help="synthetic clips as jitter-path[-intensity], or 'none' (default: "
                         + ", ".join("-".join(s) for s in SYNTH) + ")")
    ap.add_argument("--real", default=None, metavar="NAME,...",
                    help="real clip file names to use (default: every .mp4 of the folder); 'none' for none")
    ap.add_argument("--data", type=Path, default=C.real_data_dir(), help="folder of real clips (default %(default)s)")
    ap.add_argument("--size", default="640x360", help="synthetic clip size WxH (default 640x360)")
    ap.add_argument("--seed", type=int, default=300, help="seed of the first synthetic clip (default 300)")
    ap.add_argument("--no-fit-check", action="store_true",
                    help="do not fit steadyframe's outputs (the check of the similarity fit)")
    ap.add_argument("--image-jitter", action="store_true",
                    help="also measure residual jitter by registering each output frame to its ideal frame "
                         "(slow; unreliable on zoomed outputs)")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the measurements (default 2)")
    C.add_output_args(ap, jitter=False)
    a = ap.parse_args(argv)
    if a.quick:
        a.frames, a.max_frames = min(a.frames, 120), min(a.max_frames, 120)
    log = C.Log(a.quiet)

    import numpy as np
    from steadyframe.bench import SynthSpec
    from steadyframe.config import build_config
    from steadyframe.render import BORDERS
    from steadyframe.types import SteadyframeError

    try:
        configs = parse_configs(a.configs or default_configs())
        synth = _synth_list(a.synthetic, a.quick)
        w, h = (int(x) for x in a.size.lower().split("x"))
        specs = [SynthSpec(size=(w, h), n_frames=a.frames, path=p, jitter=j, intensity=i, seed=a.seed + k)
                 for k, (j, p, i) in enumerate(synth)]
    except (SteadyframeError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cfg = build_config()
    notes = []
    vidstab = parse_vidstab(a.vidstab)
    if vidstab and not _peers.peers_available()["vidstab_ffmpeg"]:
        notes.append("vid.stab (FFmpeg with libvidstab) is missing here: not run. Install it with "
                     "`bash benchmarks/setup_peers.sh`.")
        vidstab = []

    clips = []
    for spec in specs:
        p = C.synth_clip(spec, log=log)
        clips.append({"name": f"{spec.jitter} {spec.intensity}, {spec.path}", "synthetic": True,
                      "src": str(p["shaky"]), "ideal": str(p["ideal"]), "shake": truth_jitter(p["truth"]),
                      "size": spec.size, "runs": {}})
    real = []
    if a.real != "none" and a.data.is_dir():
        real = sorted(a.data.glob("*.mp4"))
        if a.real:
            want = {s.strip() for s in a.real.split(",") if s.strip()}
            missing = want - {r.name for r in real}
            if missing:
                print(f"error: --real: no clip {', '.join(sorted(missing))} in {a.data}", file=sys.stderr)
                return 2
            real = [r for r in real if r.name in want]
        elif a.quick and real:
            real = [r for r in real if r.name == QUICK_REAL] or real[:1]
    elif a.real != "none":
        notes.append(f"no real clips: {a.data} does not exist.")
    for r in real:
        log(f"cutting {r.name} to {a.max_frames} frames")
        clips.append({"name": r.stem, "synthetic": False, "src": str(cut_clip(r, a.max_frames)),
                      "ideal": None, "shake": None, "runs": {}})

    transcode = _peers.peers_available()["transcode_ffmpeg"]
    labels = ["input"] + (["transcode"] if transcode else [])
    labels += [lab for lab, _ in configs] + [lab for lab, _ in vidstab]
    tasks = []  # (clip, label, measure_output arguments)
    tmpdir = tempfile.TemporaryDirectory(prefix="sf_framing_")
    tmp = Path(tmpdir.name)
    try:
        for ci, clip in enumerate(clips):
            clip["runs"]["input"] = {"zoom_mean": 1.0, "zoom_max": 1.0, "uncovered_frames": 0.0,
                                     "uncovered_mean": 0.0, "uncovered_max": 0.0, "source": "-"}
            tasks.append((clip, "input", (clip["src"], clip["src"], clip["ideal"], False)))
            if transcode:
                dst = tmp / f"c{ci}_tc.mp4"
                try:
                    _peers.run_transcode_ffmpeg(clip["src"], dst, crf=cfg.render.crf, preset=cfg.render.preset)
                except _peers.PeerError as e:
                    clip["runs"]["transcode"] = {"error": str(e).splitlines()[0]}
                else:
                    clip["runs"]["transcode"] = dict(clip["runs"]["input"])
                    tasks.append((clip, "transcode", (str(dst), clip["src"], clip["ideal"], False)))
            for k, (label, opts) in enumerate(configs):
                dst = tmp / f"c{ci}_sf{k}.mp4"
                log(f"{clip['name']}: steadyframe {label}")
                try:
                    run = run_steadyframe(clip["src"], dst, opts)
                except _peers.PeerError as e:
                    log(f"FAILED: {e}")
                    clip["runs"][label] = {"error": str(e).splitlines()[0]}
                    continue
                s = run["summary"]
                plan = plan_figures(run)
                clip["runs"][label] = {"fps": (run["frames"] or s["frames"]) / run["seconds"], "size": run["size"],
                                       "zoom_mean": s.get("mean_zoom"), "zoom_max": s.get("max_zoom"),
                                       "summary_zoom": s.get("mean_zoom"), "plan": plan,
                                       "uncovered_frames": plan["uncovered_frames"],
                                       "uncovered_mean": plan["uncovered_mean"],
                                       "uncovered_max": plan["uncovered_max"], "source": "run",
                                       "correction": run["correction"]}
                tasks.append((clip, label, (str(dst), clip["src"], clip["ideal"], not a.no_fit_check)))
            for k, (label, transform) in enumerate(vidstab):
                dst = tmp / f"c{ci}_vs{k}.mp4"
                log(f"{clip['name']}: {label}")
                try:
                    run = run_vidstab(clip["src"], dst, transform, a.vidstab_detect,
                                      crf=cfg.render.crf, preset=cfg.render.preset)
                except _peers.PeerError as e:
                    log(f"FAILED: {e}")
                    clip["runs"][label] = {"error": str(e).splitlines()[0]}
                    continue
                clip["runs"][label] = {"fps": run["frames"] / run["seconds"], "source": "fit"}
                tasks.append((clip, label, (str(dst), clip["src"], clip["ideal"], True)))
        log(f"measuring {len(tasks)} videos ({a.jobs} processes)")
        args = [(o, s, (i if a.image_jitter else None), f) for _, _, (o, s, i, f) in tasks]
        # spawn, not fork: forking after OpenCV/PyAV threads ran can deadlock the workers
        with ProcessPoolExecutor(max_workers=max(1, a.jobs), mp_context=multiprocessing.get_context("spawn")) as ex:
            for (clip, label, _), m in zip(tasks, ex.map(_measure_task, args)):
                r = clip["runs"][label]
                fits = m.pop("fits", None)
                r["measure"] = m
                if clip["shake"] is not None:
                    if label in ("input", "transcode"):
                        r["jitter_px"] = output_jitter(np.tile(np.eye(3), (len(clip["shake"]), 1, 1)),
                                                       clip["shake"], clip["size"])
                    elif r.get("correction") is not None:
                        r["jitter_px"] = output_jitter(r["correction"], clip["shake"], clip["size"])
                    if fits is not None:
                        r["fit_jitter_px"] = output_jitter(fits, clip["shake"], clip["size"])
                        if r["source"] == "fit":
                            r["jitter_px"] = r["fit_jitter_px"]
                r.pop("correction", None)
                if "fit_scale" in m:
                    from steadyframe.io import probe

                    pr = probe(clip["src"])
                    r["fit"] = fit_figures(m, (pr.width, pr.height))
                    if r["source"] == "fit":
                        r.update(zoom_mean=r["fit"]["scale_mean"], zoom_max=r["fit"]["scale_max"],
                                 uncovered_frames=r["fit"]["uncovered_frames"],
                                 uncovered_mean=r["fit"]["uncovered_mean"],
                                 uncovered_max=r["fit"]["uncovered_max"])
                log(f"measured {clip['name']} / {label}: roughness {m['roughness_px']:.3f}, "
                    f"black fill detected in {100 * m['border_frames']:.1f} % of the frames")
    finally:
        tmpdir.cleanup()

    text = report(clips, labels, argv=argv, notes=notes, borders=", ".join(sorted(BORDERS.names())),
                  image_jitter=a.image_jitter)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
        raw = [{k: v for k, v in c.items() if k != "shake"} for c in clips]
        Path(str(a.out) + ".json").write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
