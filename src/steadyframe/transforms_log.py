"""The transforms log: raw per-frame measurements and what was done with them.

Specified in ``docs/transforms-log.md``.  JSON lines (``.jsonl``/``.json``) or
CSV (``.csv``); version :data:`FORMAT_VERSION`.  The log keeps the *raw*
inter-frame motions, so a video can be re-rendered from it with another
smoother or border policy without re-analysis (:func:`read_log`).
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .types import FitStatus, FrameReport, InputError, OutputError

__all__ = ["FORMAT", "FORMAT_VERSION", "TransformsLog", "write_log", "read_log"]

FORMAT = "steadyframe-transforms"
FORMAT_VERSION = 1

_MAT = ("motion", "trajectory", "smoothed", "correction")
_CSV_SCALARS = ("index", "time", "status", "reason", "keypoints", "matches", "inliers", "rmse", "zoom")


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


def _num(x: float) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _rows(log: TransformsLog):
    for i, r in enumerate(log.reports):
        yield {
            "index": r.index,
            "time": r.time,
            "status": r.status.value,
            "reason": r.reason,
            "keypoints": r.n_keypoints,
            "matches": r.n_matches,
            "inliers": r.n_inliers,
            "rmse": _num(r.rmse),
            "zoom": _num(log.zoom[i]),
            "motion": np.asarray(r.motion, dtype=float).ravel().tolist(),
            "trajectory": log.trajectory[i].ravel().tolist(),
            "smoothed": log.smoothed[i].ravel().tolist(),
            "correction": log.correction[i].ravel().tolist(),
            "timings_ms": {k: round(v, 3) for k, v in r.timings_ms.items()},
        }


def write_log(path: str | os.PathLike, log: TransformsLog) -> Path:
    """Write ``log`` to ``path`` (format by extension: ``.csv`` or JSON lines), atomically."""
    path = Path(path)
    header = dict(log.header, format=FORMAT, version=FORMAT_VERSION)
    if not path.parent.exists():
        raise OutputError(f"cannot write transforms log {path}: directory {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".sf-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as f:
            if path.suffix.lower() == ".csv":
                f.write("# " + json.dumps(header) + "\n")
                cols = list(_CSV_SCALARS) + [f"{m}_{k}" for m in _MAT for k in range(9)]
                w = csv.writer(f)
                w.writerow(cols)
                for row in _rows(log):
                    w.writerow([row[c] if row[c] is not None else "" for c in _CSV_SCALARS]
                               + [v for m in _MAT for v in row[m]])
                if log.summary:
                    f.write("# summary " + json.dumps(log.summary) + "\n")
            else:
                f.write(json.dumps(header) + "\n")
                for row in _rows(log):
                    f.write(json.dumps(row) + "\n")
                if log.summary:
                    f.write(json.dumps({"summary": log.summary}) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _report(row: dict) -> FrameReport:
    rmse = row.get("rmse")
    return FrameReport(
        index=int(row["index"]),
        time=None if row.get("time") in (None, "") else float(row["time"]),
        n_keypoints=int(row.get("keypoints") or 0),
        n_matches=int(row.get("matches") or 0),
        n_inliers=int(row.get("inliers") or 0),
        rmse=float("nan") if rmse in (None, "") else float(rmse),
        status=FitStatus(row.get("status", "ok")),
        reason=row.get("reason") or "",
        motion=np.asarray(row["motion"], dtype=np.float64).reshape(3, 3),
        timings_ms=row.get("timings_ms") or {},
    )


def read_log(path: str | os.PathLike) -> TransformsLog:
    """Read a log written by :func:`write_log`; InputError if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"transforms log {path} does not exist")
    rows: list[dict[str, Any]] = []
    summary: dict = {}
    try:
        with open(path, newline="") as f:
            if path.suffix.lower() == ".csv":
                first = f.readline()
                if not first.startswith("# "):
                    raise ValueError("no header line")
                header = json.loads(first[2:])
                lines = []
                for line in f:
                    if line.startswith("# summary "):
                        summary = json.loads(line[len("# summary "):])
                    else:
                        lines.append(line)
                for rec in csv.DictReader(lines):
                    row: dict[str, Any] = {k: rec[k] for k in _CSV_SCALARS}
                    for m in _MAT:
                        row[m] = [float(rec[f"{m}_{k}"]) for k in range(9)]
                    rows.append(row)
            else:
                header = json.loads(f.readline())
                for line in f:
                    if not line.strip():
                        continue
                    rec = json.loads(line)
                    if "summary" in rec:
                        summary = rec["summary"]
                    else:
                        rows.append(rec)
    except (ValueError, KeyError, UnicodeDecodeError) as exc:
        raise InputError(f"{path} is not a steadyframe transforms log ({exc})") from None
    if header.get("format") != FORMAT:
        raise InputError(f"{path} is not a steadyframe transforms log")
    if int(header.get("version", 0)) > FORMAT_VERSION:
        raise InputError(f"{path} has transforms log version {header['version']}; this steadyframe reads up to {FORMAT_VERSION}")
    if not rows:
        raise InputError(f"transforms log {path} has no frames")
    mats = {m: np.stack([np.asarray(r[m], dtype=np.float64).reshape(3, 3) for r in rows]) for m in _MAT[1:]}
    zoom = np.array([float(r["zoom"]) if r.get("zoom") not in (None, "") else 1.0 for r in rows])
    return TransformsLog(header, [_report(r) for r in rows], mats["trajectory"], mats["smoothed"],
                         mats["correction"], zoom, summary)


def stack_reports(reports: Sequence[FrameReport]) -> np.ndarray:
    """(N-1, 3, 3) inter-frame motions of ``reports`` (report 0 is the first frame)."""
    return np.stack([r.motion for r in reports[1:]]) if len(reports) > 1 else np.zeros((0, 3, 3))
