"""Options and helpers every benchmark shares.

Benchmarks run from the repository root with the project's interpreter,
``.venv/bin/python -m benchmarks NAME [options]``.  This module gives them one
way to build their command line (:func:`parser`, :func:`add_output_args`), to
quote the command that produced a report (:func:`command`), to find the real
clips (:func:`real_data_dir`), to synthesize and cache clips
(:func:`synth_clip`; cached under ``benchmarks/_work/synth``, keyed by their
spec, so a second run does not synthesize them again) and to print Markdown
tables.  It imports only the standard library at import time.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import shlex
import shutil
import statistics
import sys
import time
from pathlib import Path
from typing import Iterable, Sequence

BENCH_DIR = Path(__file__).resolve().parent
REPO = BENCH_DIR.parent
WORK_DIR = BENCH_DIR / "_work"


# ------------------------------------------------------------------ command line
def short_name(module: str) -> str:
    """``"benchmarks.peers"`` -> ``"peers"`` (the name ``python -m benchmarks`` takes);
    ``"__main__"`` (run as ``python -m benchmarks.peers``) -> the module's real name."""
    if module == "__main__":
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        module = spec.name if spec is not None else module
    return module.rsplit(".", 1)[-1]


def parser(module: str, doc: str | None) -> argparse.ArgumentParser:
    """The argument parser of benchmark ``module`` (pass ``__name__``, ``__doc__``).

    Its program name is ``python -m benchmarks NAME``, its description the
    first paragraph of ``doc`` and its epilog the rest, shown as written.
    """
    text = (doc or "").strip()
    first, _, rest = text.partition("\n\n")
    return argparse.ArgumentParser(prog=f"python -m benchmarks {short_name(module)}",
                                   description=" ".join(first.split()), epilog=rest or None,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def command(module: str, argv: Sequence[str] | None) -> str:
    """The command line that reproduces this run, for the report's ``Command:`` line."""
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join([".venv/bin/python -m benchmarks", short_name(module), *map(shlex.quote, args)])


def real_data_dir() -> Path:
    """The folder of real clips: ``shared/data/real`` in or beside the repository
    (the first that exists; the one beside it when neither does)."""
    for p in (REPO / "shared" / "data" / "real", REPO.parent / "shared" / "data" / "real"):
        if p.is_dir():
            return p
    return REPO.parent / "shared" / "data" / "real"


# ------------------------------------------------------------------ clips
def synth_clip(spec, *, codec: str = "h264", cache: Path | None = None, ideal: bool = True,
               encoder_preset: str | None = None, log=None) -> dict:
    """Paths (``shaky``, ``ideal``, ``truth``, ``dir``) of the clip of ``spec``,
    synthesized into ``cache/<hash>/`` unless already there.

    ``ideal=False`` writes only the shaky clip (for long clips: the lossless
    ideal clip would be several GB).  The shaky h264 clip is encoded by
    ``steadyframe.bench.write_clip`` (libx264 crf 18, preset medium), or with
    ``encoder_preset`` (e.g. "veryfast", crf 18, via ``steadyframe.io.VideoSink``)
    when given, which is much quicker for long clips.
    """
    from steadyframe.bench import synthesize, write_clip

    cache = Path(cache or WORK_DIR / "synth")
    key = json.dumps({"spec": spec.to_dict(), "codec": codec, "ideal": ideal, "enc": encoder_preset, "v": 1},
                     sort_keys=True)
    h = hashlib.sha1(key.encode()).hexdigest()[:12]
    d = cache / f"{spec.jitter}-{spec.intensity}-{spec.size[0]}x{spec.size[1]}-{spec.n_frames}f-s{spec.seed}-{h}"
    done = d / "spec.json"
    ext = ".mp4" if codec == "h264" else ".mkv"
    paths = {"dir": d, "shaky": d / f"shaky{ext}", "ideal": d / "ideal.mkv", "truth": d / "truth.json"}
    if done.exists():
        return paths
    if d.exists():
        shutil.rmtree(d)
    t0 = time.perf_counter()
    clip = synthesize(spec)
    if ideal and encoder_preset is None:
        write_clip(clip, d, codec=codec)
    else:
        from steadyframe.bench.synth import _encode
        from steadyframe.io import VideoSink

        d.mkdir(parents=True, exist_ok=True)
        if encoder_preset is None:
            _encode(clip.shaky_frames(), paths["shaky"], clip.size, spec.fps, codec)
        else:
            with VideoSink(paths["shaky"], width=clip.size[0], height=clip.size[1], fps=spec.fps, codec=codec,
                           crf=18, preset=encoder_preset) as sink:
                for img in clip.shaky_frames():
                    sink.write(img)
        if ideal:
            _encode(clip.ideal_frames(), paths["ideal"], clip.size, spec.fps, "ffv1")
            paths["truth"].write_text(json.dumps(clip.truth_dict()))
    done.write_text(key)
    if log:
        log(f"synthesized {d.name} in {time.perf_counter() - t0:.1f} s")
    return paths


# ------------------------------------------------------------------ stats
def median(xs: Iterable[float]) -> float:
    v = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return statistics.median(v) if v else float("nan")


def spread(xs: Sequence[float]) -> str:
    """``min-max`` of xs, for showing the noise of repeated timings."""
    v = [x for x in xs if x is not None and not math.isnan(x)]
    if len(v) < 2:
        return ""
    return f"{min(v):.1f}-{max(v):.1f}"


# ------------------------------------------------------------------ output
def fmt(x, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        return f"{x:.{digits}f}"
    return str(x)


def table(headers: Sequence[str], rows: Iterable[Sequence], digits: int = 2) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(fmt(c, digits) for c in r) + " |")
    return "\n".join(lines)


def loadavg() -> str:
    try:
        a = os.getloadavg()
        return f"{a[0]:.2f} {a[1]:.2f} {a[2]:.2f}"
    except OSError:
        return "?"


def environment() -> str:
    """One Markdown paragraph: machine, versions, load."""
    import av
    import cv2
    import numpy

    try:
        import steadyframe

        sfv = getattr(steadyframe, "__version__", "?")
    except Exception:  # pragma: no cover
        sfv = "?"
    return (f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
            f"steadyframe {sfv}, OpenCV {cv2.__version__}, PyAV {av.__version__}, NumPy {numpy.__version__}. "
            f"Load average (1/5/15 min) at start: {loadavg()}.")


def add_output_args(ap, *, jitter: bool = True) -> None:
    """The output options of the long benchmarks: --no-jitter/--jobs (when it measures jitter), --out, --quiet."""
    if jitter:
        ap.add_argument("--no-jitter", action="store_true", help="skip the residual-jitter measurements")
        ap.add_argument("--jobs", type=int, default=2, help="processes for the jitter measurements (default 2)")
    ap.add_argument("--out", default=None, help="also write the report here (and raw numbers to OUT.json)")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")


class Log:
    """Progress messages to stderr (stdout carries only the Markdown report)."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:7.1f}s load {loadavg()}] {msg}", file=sys.stderr, flush=True)


def parse_value(v: str):
    """'3' -> 3, '0.5' -> 0.5, 'true' -> True, 'none' -> None, else the string."""
    low = v.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    for t in (int, float):
        try:
            return t(v)
        except ValueError:
            pass
    return v


def parse_variant(text: str) -> tuple[str, dict]:
    """``name=opt=val,opt=val`` -> (name, {opt: val}); options are steadyframe flat options."""
    name, sep, rest = text.partition("=")
    if not sep or not name or not rest:
        raise ValueError(f"variant must look like name=opt=val[,opt=val...], got {text!r}")
    opts = {}
    for part in rest.split(","):
        k, s, v = part.partition("=")
        if not s or not k:
            raise ValueError(f"bad option {part!r} in variant {text!r} (want opt=val)")
        opts[k.strip()] = parse_value(v.strip())
    return name, opts
