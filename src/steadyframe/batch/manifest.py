"""The batch manifest: an SQLite database in the output folder, a row per input.

A row holds the input's fingerprint (size, modification time, SHA-256 of its
first MiB), the hash of the settings it was stabilized with, its status
(``pending`` while submitted, then ``done`` or ``failed``), timings, frame and
fallback counts, the run summary (JSON), the one-line error of a failure and
small JPEG thumbnails of a middle frame before and after.  Every finished file
is committed on its own, so an interrupted batch keeps all it finished.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

from ..types import OutputError

__all__ = ["MANIFEST_NAME", "Fingerprint", "Manifest", "fingerprint", "settings_hash"]

MANIFEST_NAME = "steadyframe-batch.sqlite"
_HEAD_BYTES = 1 << 20

_SCHEMA = """
CREATE TABLE IF NOT EXISTS files (
    input       TEXT PRIMARY KEY,
    output      TEXT NOT NULL,
    size        INTEGER,
    mtime_ns    INTEGER,
    head_sha256 TEXT,
    settings    TEXT,
    status      TEXT NOT NULL,
    error       TEXT,
    frames      INTEGER,
    fallbacks   INTEGER,
    submitted   REAL,
    started     REAL,
    finished    REAL,
    seconds     REAL,
    worker      TEXT,
    summary     TEXT,
    thumb_in    BLOB,
    thumb_out   BLOB
);
CREATE TABLE IF NOT EXISTS settings (
    hash    TEXT PRIMARY KEY,
    preset  TEXT,
    options TEXT
);
"""


@dataclass(frozen=True)
class Fingerprint:
    """What identifies an input's content cheaply: size, mtime (ns) and the SHA-256 of its first MiB."""

    size: int
    mtime_ns: int
    head_sha256: str


def fingerprint(path: str | os.PathLike) -> Fingerprint:
    """The :class:`Fingerprint` of the file at ``path`` (reads at most its first MiB)."""
    st = os.stat(path)
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read(_HEAD_BYTES))
    return Fingerprint(st.st_size, st.st_mtime_ns, h.hexdigest())


def settings_hash(preset: str, options: dict[str, Any], extra: dict[str, Any] | None = None) -> str:
    """A short hash of the complete settings ``preset`` + ``options`` resolve to
    (so spelling the same settings differently gives the same hash), plus
    ``extra`` (batch choices that change the output, e.g. the container)."""
    from ..config import build_config

    cfg = build_config(preset, **{k: v for k, v in options.items() if v is not None})
    doc = {"config": cfg.to_dict(), "extra": extra or {}}
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class Manifest:
    """The manifest database of one output folder (created on first use).

    Use as a context manager, or call :meth:`close`.  Not shared between
    processes: the batch's client process is its only writer.
    """

    def __init__(self, out_dir: str | os.PathLike, *, create: bool = True):
        self.path = Path(out_dir) / MANIFEST_NAME
        if not create and not self.path.is_file():
            raise OutputError(f"{out_dir}: no batch manifest ({MANIFEST_NAME}) in this folder")
        try:
            if create:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, timeout=30)
            self._db.executescript(_SCHEMA)
            self._db.commit()
        except (OSError, sqlite3.Error) as e:
            raise OutputError(f"cannot open the batch manifest {self.path}: {e}") from None
        self._db.row_factory = sqlite3.Row

    def __enter__(self) -> "Manifest":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the database (everything recorded is already committed)."""
        self._db.close()

    def record_settings(self, digest: str, preset: str, options: dict[str, Any]) -> None:
        """Remember which preset and options ``digest`` stands for."""
        self._db.execute("INSERT OR REPLACE INTO settings VALUES (?, ?, ?)",
                         (digest, preset, json.dumps(options, sort_keys=True, default=str)))
        self._db.commit()

    def get(self, source: str) -> sqlite3.Row | None:
        """The row of input ``source`` (an absolute path), or None."""
        return self._db.execute("SELECT * FROM files WHERE input = ?", (source,)).fetchone()

    def is_finished(self, source: str, fp: Fingerprint, digest: str, out_dir: str | os.PathLike, *,
                    failed: bool = True) -> bool:
        """Whether ``source`` with this fingerprint was already run with settings ``digest``:
        done (and its output is still there) or, with ``failed``, failed (it would fail the same way)."""
        row = self.get(source)
        if row is None or row["settings"] != digest:
            return False
        if (row["size"], row["mtime_ns"], row["head_sha256"]) != (fp.size, fp.mtime_ns, fp.head_sha256):
            return False
        if row["status"] == "done":
            return (Path(out_dir) / row["output"]).is_file()
        return failed and row["status"] == "failed"

    def mark_pending(self, source: str, output: str, fp: Fingerprint, digest: str) -> None:
        """Record that ``source`` was submitted (its previous results are dropped)."""
        self._db.execute(
            "INSERT OR REPLACE INTO files (input, output, size, mtime_ns, head_sha256, settings, status, submitted)"
            " VALUES (?, ?, ?, ?, ?, ?, 'pending', ?)",
            (source, output, fp.size, fp.mtime_ns, fp.head_sha256, digest, time.time()))
        self._db.commit()

    def mark_finished(self, source: str, result: dict[str, Any]) -> None:
        """Record a task's result (see :func:`steadyframe.batch.task.stabilize_file`) and commit."""
        summary = result.get("summary")
        self._db.execute(
            "UPDATE files SET status = ?, error = ?, frames = ?, fallbacks = ?, started = ?, finished = ?,"
            " seconds = ?, worker = ?, summary = ?, thumb_in = ?, thumb_out = ? WHERE input = ?",
            (result["status"], result.get("error"), result.get("frames"), result.get("fallbacks"),
             result.get("started"), result.get("finished"), result.get("seconds"), result.get("worker"),
             json.dumps(summary, default=str) if summary is not None else None,
             result.get("thumb_in"), result.get("thumb_out"), source))
        self._db.commit()

    def settings(self) -> list[tuple[str, str, str]]:
        """Every recorded settings hash with its preset and options (JSON)."""
        return [tuple(r) for r in self._db.execute("SELECT hash, preset, options FROM settings")]

    def rows(self) -> Iterator[sqlite3.Row]:
        """Every row, by output name."""
        yield from self._db.execute("SELECT * FROM files ORDER BY output")
