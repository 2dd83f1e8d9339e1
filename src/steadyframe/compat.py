"""Options of other stabilizers, mapped onto steadyframe's flat settings.

Two vocabularies are understood:

* vid.stab, as FFmpeg's ``vidstabdetect`` and ``vidstabtransform`` filters
  take it: ``"shakiness=8:smoothing=15:optzoom=1"`` (both filters' options in
  one string; a leading ``vidstabdetect=`` or ``vidstabtransform=`` and a
  ``,`` between the two filters are accepted too) -- :func:`vidstab_options`;
* the Python ``vidstab`` package (``VidStab(kp_method=...)`` and its
  ``stabilize(..., smoothing_window=30, border_type="black",
  border_size=0)``) -- :func:`vidstab_python_options`.

Both return a dict of flat options for :func:`steadyframe.stabilize` and
:func:`steadyframe.config.build_config`::

    sf.stabilize("in.mp4", "out.mp4", **vidstab_options("smoothing=15:optzoom=2"))

An option is mapped when steadyframe has a setting with the same meaning;
options that only tune how the other tool measures motion, or only what it
prints or which file it reads, are checked and ignored (nothing in the result
depends on them); options that would change the result in a way steadyframe
cannot reproduce raise :class:`~steadyframe.types.OptionError` naming them.
Options left out keep steadyframe's defaults, not the other tool's.  The
table in ``docs/compat.md`` lists every option and what becomes of it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

from .types import OptionError

__all__ = [
    "VIDSTAB_IGNORED",
    "VIDSTAB_MAPPED",
    "VIDSTAB_PYTHON_IGNORED",
    "KP_METHODS",
    "keep_border",
    "add_compat_flags",
    "compat_cli_options",
    "parse_vidstab",
    "vidstab_options",
    "vidstab_python_options",
    "parse_vidstab_python",
    "merge_options",
]

#: vid.stab options turned into steadyframe settings.
VIDSTAB_MAPPED = ("accuracy", "smoothing", "optalgo", "zoom", "optzoom", "zoomspeed", "maxshift", "maxangle",
                  "crop", "tripod", "interpol", "relative", "invert")
#: vid.stab options accepted (their values checked) and ignored: they tune vid.stab's own block search or
#: say what it draws, prints or which transforms file it reads or writes; none changes what the output shows.
VIDSTAB_IGNORED = ("shakiness", "stepsize", "mincontrast", "show", "result", "input", "fileformat", "debug")
#: python vidstab arguments accepted and ignored (progress display, on-screen playback).
VIDSTAB_PYTHON_IGNORED = ("show_progress", "playback")

_FILTERS = ("vidstabdetect", "vidstabtransform")


# --------------------------------------------------------------------------- parsing


def _unquote(s: str) -> str:
    s = s.strip()
    if len(s) >= 2 and s[0] == s[-1] and s[0] in "'\"":
        return s[1:-1]
    return s


def parse_vidstab(spec: str) -> dict[str, str]:
    """``"key=value:key=value"`` (FFmpeg filter option syntax) as a dict of strings.

    A leading filter name (``vidstabdetect=``, ``vidstabtransform=``) is
    dropped, and a ``,`` may separate the two filters' option lists.  A key
    given twice keeps its last value, as FFmpeg does, except ``tripod``:
    ``vidstabtransform=tripod=1`` only switches on the tripod whose reference
    frame ``vidstabdetect=tripod=N`` chose, so it keeps ``N``.  Raises OptionError for
    an item without ``=`` or with an empty key.
    """
    if not isinstance(spec, str):
        raise OptionError(f"vid.stab options must be a 'key=value:key=value' string, got {spec!r}")
    out: dict[str, str] = {}
    for chain in spec.split(","):
        chain = chain.strip()
        transform_side = False
        for name in _FILTERS:
            if chain.startswith(name + "=") or chain == name:
                transform_side = name == "vidstabtransform"
                chain = chain[len(name) + 1:]
                break
        for item in chain.split(":"):
            item = item.strip()
            if not item:
                continue
            key, eq, value = item.partition("=")
            key = key.strip().lower()
            if not eq or not key:
                raise OptionError(f"vid.stab option {item!r} is not key=value")
            if key == "tripod" and transform_side and _unquote(value) == "1" and "tripod" in out:
                continue  # vidstabtransform's tripod=1 switches on the mode whose frame vidstabdetect chose
            out[key] = _unquote(value)
    return out


def parse_vidstab_python(spec: str) -> dict[str, str]:
    """``"smoothing_window=30,border_type=black"`` as a dict of strings (OptionError if malformed)."""
    if not isinstance(spec, str):
        raise OptionError(f"python vidstab options must be a 'key=value,key=value' string, got {spec!r}")
    out: dict[str, str] = {}
    for item in spec.split(","):
        item = item.strip()
        if not item:
            continue
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise OptionError(f"python vidstab option {item!r} is not key=value")
        out[key] = _unquote(value)
    return out


# --------------------------------------------------------------------------- values


def _number(tool: str, key: str, value: Any, *, integer: bool = False, lo: float | None = None,
            hi: float | None = None) -> float | int:
    try:
        if isinstance(value, bool):
            raise ValueError
        x = float(value)
        if not math.isfinite(x) or (integer and x != int(x)):
            raise ValueError
    except (TypeError, ValueError):
        kind = "an integer" if integer else "a number"
        raise OptionError(f"{tool} {key}={value!r}: must be {kind}") from None
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        rng = f"at least {_fmt(lo)}" if hi is None else f"in [{_fmt(lo)}, {_fmt(hi)}]"
        raise OptionError(f"{tool} {key}={value!r}: must be {rng}")
    return int(x) if integer else x


def _fmt(x) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def _choice(tool: str, key: str, value: Any, choices) -> str:
    v = str(value).strip().lower()
    if v not in choices:
        raise OptionError(f"{tool} {key}={value!r}: choose one of {', '.join(choices)}")
    return v


def _registered(kind: str, name: str) -> bool:
    import importlib

    module, attr = {"border": ("render", "BORDERS"), "channel": ("features", "CHANNELS")}[kind]
    return name in getattr(importlib.import_module(f"steadyframe.{module}"), attr).names()


def _flat_option(name: str) -> bool:
    from .config import OPTIONS

    return name in OPTIONS


def keep_border() -> str:
    """The border that stands for vid.stab's ``crop=keep``: ``fill`` when registered, else ``replicate``.

    ``keep`` shows, in the uncovered band, what earlier frames had there;
    ``fill`` (pixels from neighbouring frames) is that; ``replicate`` (the
    edge pixels stretched outwards) is the closest stand-in without it.
    """
    return "fill" if _registered("border", "fill") else "replicate"


# --------------------------------------------------------------------------- vid.stab

_VS = "vid.stab"
_INTERPOL = {"no": "nearest", "linear": "linear", "bilinear": "linear", "bicubic": "cubic"}
_OPTALGO = {"gauss": "gaussian", "opt": "gaussian", "avg": "average"}


def vidstab_options(spec: str | Mapping[str, Any]) -> dict[str, Any]:
    """Flat steadyframe options with the meaning of vid.stab's ``spec``.

    ``spec`` is FFmpeg's ``key=value:key=value`` syntax (see
    :func:`parse_vidstab`) or a mapping of the same keys.  The result holds
    only the settings ``spec`` decides; pass it to
    :func:`steadyframe.stabilize` or :func:`steadyframe.config.build_config`
    as keywords (later keywords override it).

    The mapping (``docs/compat.md`` has the table):

    * ``smoothing=N`` -- a Gaussian path of radius ``N`` (vid.stab's window of
      ``2N+1`` frames, sigma ``N/2``, is ours); ``smoothing=0`` is vid.stab's
      static camera, the ``lock`` smoother; ``optalgo=avg`` makes it an
      average over the same window;
    * ``optzoom=0|1|2`` -- border ``black``/``keep`` (as ``crop`` says, no
      zoom), ``crop`` (one zoom, no border), ``adaptive`` (a zoom that follows
      the path); ``zoom=P`` -- ``extra_zoom=P`` percent on top;
    * ``maxshift=PX`` / ``maxangle=RAD`` -- ``max_shift`` in pixels /
      ``max_angle`` in degrees (-1: no limit);
    * ``crop=keep|black`` -- with ``optzoom=0`` the border: black, or
      :func:`keep_border`;
    * ``tripod=N`` (frames counted from 1; 0 is off) -- the camera locked to
      frame ``N`` (``lock`` smoother, reference ``N - 1``, ``crop`` border);
    * ``interpol=no|linear|bilinear|bicubic`` -- nearest / linear / linear /
      cubic;
    * ``accuracy=1..15`` -- keypoints per frame in the same proportion of
      steadyframe's default as ``accuracy/15`` of vid.stab's fields.

    Raises OptionError (one line, naming the option) for an unknown option,
    a bad value, or one steadyframe cannot honour (``invert=1``,
    ``relative=0`` without ``tripod``, ``maxangle=0``, ...).
    """
    opts = parse_vidstab(spec) if isinstance(spec, str) else _lowered(spec, _VS)
    unknown = sorted(set(opts) - set(VIDSTAB_MAPPED) - set(VIDSTAB_IGNORED))
    if unknown:
        raise OptionError(f"unknown vid.stab option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(VIDSTAB_MAPPED + VIDSTAB_IGNORED))}")
    out: dict[str, Any] = {}
    g = opts.get

    # detection-side options with no counterpart: range-checked, then ignored
    if "shakiness" in opts:
        _number(_VS, "shakiness", g("shakiness"), integer=True, lo=1, hi=10)
    if "stepsize" in opts:
        _number(_VS, "stepsize", g("stepsize"), integer=True, lo=1, hi=32)
    if "mincontrast" in opts:
        _number(_VS, "mincontrast", g("mincontrast"), lo=0, hi=1)
    if "show" in opts:
        _number(_VS, "show", g("show"), integer=True, lo=0, hi=2)
    if "fileformat" in opts:
        _number(_VS, "fileformat", g("fileformat"), integer=True, lo=1, hi=2)
    if "debug" in opts:
        _number(_VS, "debug", g("debug"), integer=True, lo=0, hi=1)

    if "accuracy" in opts:
        from .config import option_default

        acc = _number(_VS, "accuracy", g("accuracy"), integer=True, lo=1, hi=15)
        out["max_keypoints"] = max(8, round(option_default("max_keypoints") * acc / 15))

    # the camera path
    tripod = _number(_VS, "tripod", g("tripod"), integer=True, lo=0) if "tripod" in opts else 0
    algo = _OPTALGO[_choice(_VS, "optalgo", g("optalgo"), tuple(_OPTALGO))] if "optalgo" in opts else None
    if "smoothing" in opts:
        n = _number(_VS, "smoothing", g("smoothing"), integer=True, lo=0, hi=10_000)
        if n == 0:
            out["smoother"] = "lock"
        else:
            out["smoother"], out["radius"] = algo or "gaussian", n
    elif algo is not None:
        out["smoother"] = algo
    if "relative" in opts:
        rel = _number(_VS, "relative", g("relative"), integer=True, lo=0, hi=1)
        if rel == 0 and not tripod:
            raise OptionError("vid.stab relative=0 (transforms relative to a fixed frame) needs tripod=N; "
                              "steadyframe measures motion between consecutive frames")
    if "invert" in opts and _number(_VS, "invert", g("invert"), integer=True, lo=0, hi=1) == 1:
        raise OptionError("vid.stab invert=1 (apply the shake instead of removing it) has no steadyframe "
                          "equivalent")
    if tripod:
        out.pop("radius", None)  # vid.stab: the tripod overrides smoothing
        out["smoother"] = "lock"
        out["border"] = "crop"
        ref = tripod - 1
        if _flat_option("reference"):
            out["reference"] = ref
        elif ref != 0:
            raise OptionError(f"vid.stab tripod={tripod}: this steadyframe locks the camera to the first "
                              "frame only (tripod=1)")

    # the frame: zoom and border
    if "optzoom" in opts:
        oz = _number(_VS, "optzoom", g("optzoom"), integer=True, lo=0, hi=2)
        if oz == 0:
            crop = _choice(_VS, "crop", g("crop"), ("keep", "black")) if "crop" in opts else "keep"
            out["border"] = "black" if crop == "black" else keep_border()
        else:
            out["border"] = "crop" if oz == 1 else "adaptive"
    elif "crop" in opts:
        # without optzoom=0 vid.stab zooms the border away (optzoom=1 is its default): nothing to fill
        _choice(_VS, "crop", g("crop"), ("keep", "black"))
    if "zoomspeed" in opts:
        _number(_VS, "zoomspeed", g("zoomspeed"), lo=0, hi=5)  # the adaptive zoom's pace follows the radius
    if "zoom" in opts:
        z = _number(_VS, "zoom", g("zoom"), lo=-100, hi=100)
        if z < -50:
            raise OptionError(f"vid.stab zoom={g('zoom')}: steadyframe zooms out by at most 50 %")
        if z:
            out["extra_zoom"] = z
    if "maxshift" in opts:
        ms = _number(_VS, "maxshift", g("maxshift"), integer=True, lo=-1)
        if ms == -1:
            out["max_shift"] = 100_000.0  # no limit
        elif ms < 2:
            raise OptionError(f"vid.stab maxshift={g('maxshift')}: steadyframe's smallest limit is 2 px "
                              "(-1: no limit)")
        else:
            out["max_shift"] = float(ms)
    if "maxangle" in opts:
        ma = _number(_VS, "maxangle", g("maxangle"), lo=-1)
        if ma == -1:
            out["max_angle"] = 90.0  # no limit (steadyframe's largest)
        elif ma <= 0:
            raise OptionError(f"vid.stab maxangle={g('maxangle')}: must be -1 (no limit) or > 0 radians")
        else:
            out["max_angle"] = min(90.0, math.degrees(ma))
    if "interpol" in opts:
        out["interpolation"] = _INTERPOL[_choice(_VS, "interpol", g("interpol"), tuple(_INTERPOL))]
    return out


def _lowered(spec: Mapping[str, Any], tool: str) -> dict[str, Any]:
    if not isinstance(spec, Mapping):
        raise OptionError(f"{tool} options must be a string or a mapping, got {type(spec).__name__}")
    return {str(k).strip().lower(): v for k, v in spec.items()}


# --------------------------------------------------------------------------- python vidstab

_VP = "python vidstab"
_BORDER_TYPES = ("black", "reflect", "replicate")
#: python vidstab keypoint detectors -> steadyframe channels (all of them tracked there with pyramidal
#: Lucas-Kanade flow; GFTT and Harris corners are what the klt channel detects and tracks).
KP_METHODS = {"GFTT": "klt", "HARRIS": "klt", "ORB": "orb", "FAST": "orb", "SIFT": "sift", "AKAZE": "akaze"}
_FOURCC = {"MJPG": "mjpeg", "AVC1": "h264", "H264": "h264", "X264": "h264", "HEVC": "hevc", "HVC1": "hevc",
           "H265": "hevc", "FFV1": "ffv1"}


def vidstab_python_options(smoothing_window: Any = None, border_type: Any = None, border_size: Any = None,
                           kp_method: Any = None, *, frame_size: tuple[int, int] | None = None,
                           **others: Any) -> dict[str, Any]:
    """Flat steadyframe options with the meaning of python vidstab's arguments.

    Arguments left as None are not set (steadyframe's defaults stay).

    * ``smoothing_window=N`` -- the ``average`` smoother over about the same
      window (radius ``N // 2``, centred where vidstab's rolling mean trails);
    * ``border_type`` -- ``black``/``reflect``/``replicate``: the same border;
    * ``border_size=B`` px -- vidstab pads (``B > 0``) or crops (``B < 0``)
      ``B`` px on every side; steadyframe keeps the frame size, so the picture
      is zoomed out (in) until it fills the same share of the width:
      ``extra_zoom = 100 * (w / (w + 2B) - 1)`` percent; needs ``frame_size``
      ``(width, height)``.  ``"auto"`` (grow the frame to the whole warped
      picture) raises OptionError;
    * ``kp_method`` -- the keypoint detector: see :data:`KP_METHODS`; a name
      registered as a steadyframe channel (lower case) is used as is;
    * ``processing_max_dim=PX`` -- ``analysis_width``; ``output_fourcc`` --
      ``codec`` (MJPG, H264/AVC1, HEVC, FFV1); ``show_progress``,
      ``playback`` are ignored; anything else raises OptionError.
    """
    out: dict[str, Any] = {}
    unknown = sorted(set(others) - {"processing_max_dim", "output_fourcc"} - set(VIDSTAB_PYTHON_IGNORED))
    if unknown:
        raise OptionError(f"python vidstab option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                          "ha{} no steadyframe equivalent".format("ve" if len(unknown) > 1 else "s"))
    if smoothing_window is not None:
        n = _number(_VP, "smoothing_window", smoothing_window, integer=True, lo=1, hi=20_000)
        out["smoother"], out["radius"] = "average", n // 2
    if border_type is not None:
        out["border"] = _choice(_VP, "border_type", border_type, _BORDER_TYPES)
    if border_size is not None:
        if isinstance(border_size, str) and border_size.strip().lower() == "auto":
            raise OptionError("python vidstab border_size='auto' grows the output frame; steadyframe keeps the "
                              "input's size (its default crop border shows no border at the least zoom)")
        b = _number(_VP, "border_size", border_size, integer=True)
        if b:
            if frame_size is None:
                raise OptionError("python vidstab border_size in pixels needs the frame size")
            w = int(frame_size[0])
            if b < 0 and -2 * b >= w:
                raise OptionError(f"python vidstab border_size={b}: crops away the whole {w} px width")
            z = 100.0 * (w / (w + 2 * b) - 1.0)
            if not -50 <= z <= 300:
                raise OptionError(f"python vidstab border_size={b}: a zoom of {z:+.0f} % on a {w} px frame; "
                                  "steadyframe zooms between -50 % and +300 %")
            out["extra_zoom"] = z
    if kp_method is not None:
        name = str(kp_method).strip()
        if name.upper() in KP_METHODS:
            out["channel"] = KP_METHODS[name.upper()]
        elif _registered("channel", name.lower()):
            out["channel"] = name.lower()
        else:
            raise OptionError(f"python vidstab kp_method={kp_method!r} has no steadyframe channel; "
                              f"choose one of {', '.join(KP_METHODS)}")
    if others.get("processing_max_dim") is not None:
        v = others["processing_max_dim"]
        if not (isinstance(v, str) and v.strip().lower() == "inf") and v != math.inf:
            out["analysis_width"] = _number(_VP, "processing_max_dim", v, integer=True, lo=16, hi=8192)
    if others.get("output_fourcc") is not None:
        fcc = str(others["output_fourcc"]).strip().upper()
        if fcc not in _FOURCC:
            raise OptionError(f"python vidstab output_fourcc={others['output_fourcc']!r}: steadyframe writes "
                              f"{', '.join(sorted(set(_FOURCC)))}")
        out["codec"] = _FOURCC[fcc]
    return out


# --------------------------------------------------------------------------- command line


def merge_options(explicit: Mapping[str, Any], *compat: Mapping[str, Any]) -> dict[str, Any]:
    """``compat`` mappings (later ones win) under the ``explicit`` options whose value is not None."""
    out: dict[str, Any] = dict(explicit)
    base: dict[str, Any] = {}
    for c in compat:
        base.update(c)
    for k, v in base.items():
        if out.get(k) is None:
            out[k] = v
    return out


def add_compat_flags(p) -> None:
    """Add ``--vidstab SPEC`` and ``--vidstab-python SPEC`` to an argparse parser."""
    g = p.add_argument_group("options of other stabilizers (explicit flags override them; see docs/compat.md)")
    g.add_argument("--vidstab", metavar="SPEC", default=None,
                   help="vid.stab options, as FFmpeg's vidstabdetect/vidstabtransform take them, "
                        "e.g. 'shakiness=8:smoothing=15:optzoom=1'")
    g.add_argument("--vidstab-python", metavar="SPEC", default=None,
                   help="python vidstab arguments, e.g. 'smoothing_window=30,border_type=black'")


def compat_cli_options(args, explicit: Mapping[str, Any]) -> dict[str, Any]:
    """The flat options of a parsed command line: ``--vidstab``/``--vidstab-python`` under the explicit flags.

    A python vidstab ``border_size`` reads the frame size from ``args.input``
    (a file; a pipe can be read only once).
    """
    parts = []
    spec = getattr(args, "vidstab", None)
    if spec is not None:
        parts.append(vidstab_options(spec))
    pspec = getattr(args, "vidstab_python", None)
    if pspec is not None:
        kw = parse_vidstab_python(pspec)
        size = None
        bs = kw.get("border_size")
        if bs is not None and bs.strip().lower() not in ("0", "auto"):
            size = _input_size(getattr(args, "input", None))
        known = {"smoothing_window", "border_type", "border_size", "kp_method"}
        parts.append(vidstab_python_options(**{k: v for k, v in kw.items() if k in known}, frame_size=size,
                                            **{k: v for k, v in kw.items() if k not in known}))
    return merge_options(explicit, *parts)


def _input_size(src) -> tuple[int, int]:
    if src is None or str(src) == "-" or not os.path.exists(str(src)):
        raise OptionError("python vidstab border_size needs an input file to read the frame size from")
    from .io import probe

    info = probe(src)
    return int(info.width), int(info.height)
