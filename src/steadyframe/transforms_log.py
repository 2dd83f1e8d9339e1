"""The transforms log: raw per-frame measurements and what was done with them.

Specified in ``docs/transforms-log.md``.  JSON lines (``.jsonl``/``.json``) or
CSV (``.csv``); version :data:`FORMAT_VERSION`.  The log keeps the *raw*
inter-frame motions, so a video can be re-rendered from it with another
smoother or border policy without re-analysis (:func:`read_log`).

Every field of :class:`~steadyframe.types.FrameReport` is written and read
back (the columns are derived from the dataclass, so a field added there
round-trips without a change here); a malformed file gives one InputError
naming the line, never another exception.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import math
import os
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .types import FitStatus, FrameReport, InputError, OutputError

__all__ = ["FORMAT", "FORMAT_VERSION", "TransformsLog", "write_log", "read_log", "stack_reports"]

FORMAT = "steadyframe-transforms"
FORMAT_VERSION = 1

#: Per-frame path matrices of the plan (not FrameReport fields).
_PLAN_MATS = ("trajectory", "smoothed", "correction")
#: The first CSV columns, in this order (the other scalar fields follow).
_CSV_FIRST = ("index", "time", "status", "reason", "keypoints", "matches", "inliers", "rmse", "zoom")
#: FrameReport fields stored under a shorter key.
_KEYS = {"n_keypoints": "keypoints", "n_matches": "matches", "n_inliers": "inliers"}


@dataclass
class TransformsLog:
    """Contents of a transforms log.

    Attributes
    ----------
    header : dict
        ``format``, ``version``, ``source``, ``width``, ``height``, ``fps``,
        ``frames``, ``config`` (the settings in effect).
    reports : list of FrameReport
        One per frame; ``reports[i].motion`` maps frame i-1 to frame i
        (identity for frame 0).
    trajectory, smoothed, correction : (N, 3, 3) arrays
    zoom : (N,) array
    summary : dict
    """

    header: dict
    reports: list[FrameReport]
    trajectory: np.ndarray
    smoothed: np.ndarray
    correction: np.ndarray
    zoom: np.ndarray
    summary: dict = field(default_factory=dict)

    @property
    def motions(self) -> np.ndarray:
        """(N-1, 3, 3): ``motions[i]`` maps frame i to frame i+1."""
        if len(self.reports) < 2:
            return np.zeros((0, 3, 3))
        return np.stack([r.motion for r in self.reports[1:]])


# ------------------------------------------------------------------ the fields


class _Bad(ValueError):
    """A value in one line of the log is malformed (message names the key)."""


def _need_int(v, key: str, lo: int = 0) -> int:
    if isinstance(v, str):
        try:
            v = int(v.strip())
        except ValueError:
            raise _Bad(f"{key} must be an integer, got {v!r}") from None
    if isinstance(v, float) and math.isfinite(v) and v == int(v):
        v = int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _Bad(f"{key} must be an integer, got {v!r}")
    if v < lo:
        raise _Bad(f"{key} must be >= {lo}, got {v}")
    return v


def _need_float(v, key: str, *, finite: bool = False) -> float:
    """A number (NaN/inf allowed unless ``finite``); None/"" is NaN."""
    if v is None or v == "":
        if finite:
            raise _Bad(f"{key} is missing")
        return float("nan")
    if isinstance(v, bool):
        raise _Bad(f"{key} must be a number, got {v!r}")
    try:
        x = float(v)
    except (TypeError, ValueError, OverflowError):
        raise _Bad(f"{key} must be a number, got {_short(v)}") from None
    if finite and not math.isfinite(x):
        raise _Bad(f"{key} must be finite, got {v!r}")
    return x


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _json_value(v):
    """``v`` as plain JSON data (numpy scalars and arrays become numbers and lists)."""
    if isinstance(v, dict):
        return {str(k): _json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_json_value(x) for x in v]
    if isinstance(v, Enum):
        return v.value
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        x = float(v)
        return x if math.isfinite(x) else None
    return v


@dataclass(frozen=True)
class _Field:
    """How one FrameReport field is stored.

    ``kind``: ``matrix`` (3x3, 9 numbers), ``enum``, ``int``, ``float``,
    ``str``, ``bool`` or ``json`` (dicts, lists, anything else: JSON data in
    a JSON line, JSON text in a CSV cell).  ``optional``: None is a value
    (an ``X | None`` annotation); a non-finite optional float is None.
    """

    name: str
    key: str
    kind: str
    default: Any
    optional: bool = False
    enum: type | None = None


def _kind_of(f: dataclasses.Field) -> _Field:
    """The storage of dataclass field ``f``: by its default value, else its annotation."""
    if f.default is not dataclasses.MISSING:
        default = f.default
    elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        default = f.default_factory()  # type: ignore[misc]
    else:
        default = dataclasses.MISSING
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    t = t.replace(" ", "")
    optional = "None" in t.split("|") or t.startswith("Optional[")
    base = t[len("Optional["):-1] if t.startswith("Optional[") else "|".join(x for x in t.split("|") if x != "None")
    key = _KEYS.get(f.name, f.name)
    if isinstance(default, np.ndarray) or base in ("np.ndarray", "ndarray"):
        return _Field(f.name, key, "matrix", default, optional)
    if isinstance(default, Enum):
        return _Field(f.name, key, "enum", default, optional, type(default))
    kinds = {bool: "bool", int: "int", float: "float", str: "str"}
    for typ, kind in kinds.items():
        if type(default) is typ or base == typ.__name__:
            return _Field(f.name, key, kind, default, optional)
    return _Field(f.name, key, "json", default, optional)


def _report_fields(cls=FrameReport) -> tuple[_Field, ...]:
    return tuple(_kind_of(f) for f in dataclasses.fields(cls))


_REPORT = FrameReport
_FIELDS = _report_fields()


def _encode(fd: _Field, v):
    if fd.kind == "matrix":
        return [float(x) for x in np.asarray(v, dtype=np.float64).ravel()]
    return _json_value(v)


def _decode(fd: _Field, v) -> Any:
    """The FrameReport value of field ``fd`` from its stored (JSON) form ``v``; None: missing."""
    k, key = fd.kind, fd.key
    if v is None:
        if fd.default is dataclasses.MISSING or k == "matrix":
            raise _Bad(f"{key} is missing")
        if fd.optional:
            return None
        return copy.deepcopy(fd.default)
    if k == "matrix":
        return _motion(v, key) if fd.name == "motion" else _matrix(v, key)
    if k == "enum":
        try:
            return fd.enum(v)
        except (ValueError, TypeError):
            allowed = ", ".join(str(m.value) for m in fd.enum)
            raise _Bad(f"{key} must be one of {allowed}, got {_short(v)}") from None
    if k == "int":
        return _need_int(v, key)
    if k == "float":
        x = _need_float(v, key)
        return None if fd.optional and not math.isfinite(x) else x
    if k == "str":
        if not isinstance(v, str):
            raise _Bad(f"{key} must be a string, got {_short(v)}")
        return v
    if k == "bool":
        if not isinstance(v, bool):
            raise _Bad(f"{key} must be true or false, got {_short(v)}")
        return v
    if isinstance(fd.default, dict):
        if not isinstance(v, dict):
            raise _Bad(f"{key} must be an object, got {_short(v)}")
        if fd.name == "timings_ms" and any(not isinstance(x, (int, float)) or isinstance(x, bool)
                                           for x in v.values()):
            raise _Bad(f"{key} must map names to numbers")
    elif isinstance(fd.default, (list, tuple)) and not isinstance(v, list):
        raise _Bad(f"{key} must be a list, got {_short(v)}")
    return v


#: A frame-to-frame motion is refused when, scaled so that its corner entry
#: is 1, an entry exceeds this or its determinant leaves [1/this, this]
#: (no camera moves a million pixels or zooms a thousandfold between frames).
_MOTION_LIMIT = 1e6


def _matrix(v, key: str) -> np.ndarray:
    if v is None:
        raise _Bad(f"{key} is missing")
    if isinstance(v, str) or not isinstance(v, (list, tuple)) or len(v) != 9:
        raise _Bad(f"{key} must be 9 numbers")
    m = np.array([_need_float(x, key, finite=True) for x in v], dtype=np.float64)
    return m.reshape(3, 3)


def _motion(v, key: str) -> np.ndarray:
    """A 3x3 frame-to-frame motion that can be chained and inverted."""
    m = _matrix(v, key)
    if m[2, 2] == 0:
        raise _Bad(f"{key} is degenerate (its last entry is 0)")
    n = m / m[2, 2]
    with np.errstate(all="ignore"):
        det = float(np.linalg.det(n))
    big = float(np.abs(n).max())
    if not big <= _MOTION_LIMIT:
        raise _Bad(f"{key} has an implausibly large entry ({big:.3g})")
    if not 1 / _MOTION_LIMIT <= abs(det) <= _MOTION_LIMIT:
        raise _Bad(f"{key} is singular or implausible (determinant {det:.3g})")
    return m


# ----------------------------------------------------------------- writing


def _rows(log: TransformsLog):
    for i, r in enumerate(log.reports):
        row = {fd.key: _encode(fd, getattr(r, fd.name)) for fd in _FIELDS}
        row["zoom"] = _json_value(float(log.zoom[i]))
        for m in _PLAN_MATS:
            row[m] = [float(x) for x in np.asarray(getattr(log, m)[i], dtype=np.float64).ravel()]
        yield row


def _csv_columns() -> tuple[list[str], list[str]]:
    """(scalar columns, matrix names): the CSV table's columns are the scalars
    then ``<matrix>_0 .. <matrix>_8`` for each matrix."""
    keys = [fd.key for fd in _FIELDS if fd.kind != "matrix"] + ["zoom"]
    scalars = [k for k in _CSV_FIRST if k in keys] + [k for k in keys if k not in _CSV_FIRST]
    mats = [fd.key for fd in _FIELDS if fd.kind == "matrix"] + list(_PLAN_MATS)
    return scalars, mats


_CSV_SCALARS, _CSV_MATS = _csv_columns()


_CSV_FIELD = {fd.key: fd for fd in _FIELDS}


def _csv_kind(key: str) -> str | None:
    fd = _CSV_FIELD.get(key)
    return fd.kind if fd is not None else None


def _csv_cell(key: str, v) -> Any:
    """A CSV cell: "" for None, JSON text for JSON and bool fields, else the value."""
    if v is None:
        return ""
    if _csv_kind(key) in ("json", "bool"):
        return json.dumps(v, default=str)
    return v


def _csv_value(key: str, cell: str):
    """The JSON-form value of one CSV cell; an empty cell is None (missing),
    except for a string field that cannot be None (the empty string)."""
    fd = _CSV_FIELD.get(key)
    if cell == "" and (fd is None or fd.kind != "str" or fd.optional):
        return None
    if _csv_kind(key) in ("json", "bool"):
        try:
            return json.loads(cell)
        except (ValueError, RecursionError):
            raise _Bad(f"{key} is not valid JSON") from None
    return cell


def write_log(path: str | os.PathLike, log: TransformsLog) -> Path:
    """Write ``log`` to ``path`` (format by extension: ``.csv`` or JSON lines), atomically.

    The file appears complete or not at all (a temporary file next to it is
    renamed onto it); its mode follows the umask (an existing file keeps its
    mode).  OutputError (one line) when it cannot be written.
    """
    from .io._atomic import atomic_path  # the video stack only when a log is written

    path = Path(path)
    header = dict(log.header, format=FORMAT, version=FORMAT_VERSION)
    if not path.parent.is_dir():
        raise OutputError(f"cannot write transforms log {path}: directory {path.parent} does not exist")
    with atomic_path(path, "transforms log") as tmp:
        try:
            with open(tmp, "w", newline="", encoding="utf-8", errors="backslashreplace") as f:
                if path.suffix.lower() == ".csv":
                    f.write("# " + json.dumps(_json_value(header), default=str) + "\n")
                    scalars, mats = _CSV_SCALARS, _CSV_MATS
                    w = csv.writer(f)
                    w.writerow(scalars + [f"{m}_{k}" for m in mats for k in range(9)])
                    for row in _rows(log):
                        w.writerow([_csv_cell(c, row[c]) for c in scalars] + [v for m in mats for v in row[m]])
                    if log.summary:
                        f.write("# summary " + json.dumps(_json_value(log.summary), default=str) + "\n")
                else:
                    f.write(json.dumps(_json_value(header), default=str) + "\n")
                    for row in _rows(log):
                        f.write(json.dumps(row, default=str) + "\n")
                    if log.summary:
                        f.write(json.dumps({"summary": _json_value(log.summary)}, default=str) + "\n")
        except OSError as e:
            raise OutputError(f"cannot write transforms log {path}: {e.strerror or e}") from None
    return path


# ----------------------------------------------------------------- reading


def _report(row: dict) -> tuple[FrameReport, dict[str, np.ndarray], float]:
    kw = {fd.name: _decode(fd, row.get(fd.key)) for fd in _FIELDS}
    mats = {m: _matrix(row.get(m), m) for m in _PLAN_MATS}
    z = row.get("zoom")
    zoom = 1.0 if z is None else _need_float(z, "zoom", finite=True)
    if zoom <= 0:
        raise _Bad(f"zoom must be positive, got {z!r}")
    return _REPORT(**kw), mats, zoom


def _text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read transforms log {path}: {e.strerror or e}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise InputError(f"{path}, line {line}: not UTF-8 text; not a steadyframe transforms log") from None


def _json_object(text: str, what: str) -> dict:
    try:
        v = json.loads(text)
    except RecursionError:
        raise _Bad(f"{what} is nested too deeply") from None
    except ValueError as e:
        raise _Bad(f"{what} is not valid JSON ({e.msg})") from None
    if not isinstance(v, dict):
        raise _Bad(f"{what} is not a JSON object")
    return v


def _check_header(path: Path, header: dict) -> None:
    if header.get("format") != FORMAT:
        raise InputError(f"{path}, line 1: not a steadyframe transforms log (no \"format\": \"{FORMAT}\" header)")
    try:
        version = _need_int(header.get("version", 1), "version", lo=1)
    except _Bad as e:
        raise InputError(f"{path}, line 1: {e}") from None
    if version > FORMAT_VERSION:
        raise InputError(f"{path} has transforms log version {version}; "
                         f"this steadyframe reads up to {FORMAT_VERSION}")


def _jsonl_records(path: Path, text: str):
    """(line number, header) first, then (line number, dict) per record."""
    lines = text.splitlines()
    first = next((i for i, t in enumerate(lines) if t.strip()), None)
    if first is None:
        raise InputError(f"transforms log {path} is empty")
    try:
        header = _json_object(lines[first], "the header")
    except _Bad as e:
        raise InputError(f"{path}, line {first + 1}: {e}; not a steadyframe transforms log") from None
    yield first + 1, header
    for i in range(first + 1, len(lines)):
        if lines[i].strip():
            yield i + 1, lines[i]


def _csv_records(path: Path, text: str):
    lines = text.splitlines(keepends=True)
    if not lines or not lines[0].startswith("# "):
        raise InputError(f"{path}, line 1: no \"# {{header}}\" line; not a steadyframe transforms log (CSV)")
    try:
        header = _json_object(lines[0][2:], "the header")
    except _Bad as e:
        raise InputError(f"{path}, line 1: {e}; not a steadyframe transforms log") from None
    yield 1, header
    body = []
    for i, line in enumerate(lines[1:], start=2):
        if line.startswith("# summary "):
            yield i, {"summary": line[len("# summary "):]}
        else:
            body.append((i, line))
    if not body:
        return
    numbers = [i for i, _ in body]
    reader = csv.reader(io.StringIO("".join(t for _, t in body), newline=""))
    try:
        columns = next(reader)
    except (StopIteration, csv.Error):
        return
    for name in ["index"] + [f"{m}_{k}" for m in _CSV_MATS for k in range(9)]:
        if name not in columns:
            raise InputError(f"{path}, line {numbers[0]}: CSV column {name} is missing")
    while True:
        start = reader.line_num
        try:
            cells = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise InputError(f"{path}, line {numbers[min(start, len(numbers) - 1)]}: {e}") from None
        line = numbers[min(start, len(numbers) - 1)]
        if not cells or not any(c.strip() for c in cells):
            continue
        if len(cells) != len(columns):
            yield line, _Bad(f"{len(cells)} cells, the table has {len(columns)} columns")
            continue
        rec: dict[str, Any] = dict(zip(columns, cells))
        try:
            row: dict[str, Any] = {k: _csv_value(k, v) for k, v in rec.items()
                                   if not any(k.startswith(m + "_") for m in _CSV_MATS)}
        except _Bad as e:
            yield line, e
            continue
        for m in _CSV_MATS:
            cells9 = [rec.get(f"{m}_{k}") for k in range(9)]
            row[m] = None if all(x is None for x in cells9) else [None if x == "" else x for x in cells9]
        yield line, row


def read_log(path: str | os.PathLike) -> TransformsLog:
    """Read a log written by :func:`write_log` (by extension: ``.csv``, else JSON lines).

    Unknown keys and columns are ignored; missing optional fields take the
    FrameReport defaults.  Frames must be listed once each, by increasing
    ``index``, with finite matrices; each ``motion`` must be invertible and
    of plausible size (see ``_MOTION_LIMIT``).

    Raises
    ------
    InputError
        One line: the file is missing, unreadable, not a transforms log, of a
        newer version, has no frames, or (naming the line) one of its lines is
        malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"transforms log {path} does not exist")
    text = _text(path)
    records = _csv_records(path, text) if path.suffix.lower() == ".csv" else _jsonl_records(path, text)
    _, header = next(records)
    _check_header(path, header)
    reports: list[FrameReport] = []
    mats: dict[str, list[np.ndarray]] = {m: [] for m in _PLAN_MATS}
    zoom: list[float] = []
    summary: dict = {}
    for line, rec in records:
        try:
            if isinstance(rec, Exception):
                raise rec
            if isinstance(rec, str):
                rec = _json_object(rec, "the line")
            if "summary" in rec and "index" not in rec:
                s = rec["summary"]
                summary = _json_object(s, "the summary") if isinstance(s, str) else s
                if not isinstance(summary, dict):
                    raise _Bad("the summary is not a JSON object")
                continue
            report, m, z = _report(rec)
        except _Bad as e:
            raise InputError(f"{path}, line {line}: {e}") from None
        except Exception as e:  # anything else a hostile line can raise is still that line's fault
            raise InputError(f"{path}, line {line}: malformed frame record ({type(e).__name__})") from None
        if reports and report.index <= reports[-1].index:
            raise InputError(f"{path}, line {line}: frame index {report.index} does not follow {reports[-1].index}")
        reports.append(report)
        for k, v in m.items():
            mats[k].append(v)
        zoom.append(z)
    if not reports:
        raise InputError(f"transforms log {path} has no frames")
    return TransformsLog(header, reports, *(np.stack(mats[m]) for m in _PLAN_MATS),
                         np.asarray(zoom, dtype=np.float64), summary)


def stack_reports(reports: Sequence[FrameReport]) -> np.ndarray:
    """(N-1, 3, 3) inter-frame motions of ``reports`` (report 0 is the first frame)."""
    return np.stack([r.motion for r in reports[1:]]) if len(reports) > 1 else np.zeros((0, 3, 3))
