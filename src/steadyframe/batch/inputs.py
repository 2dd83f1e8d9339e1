"""Which files a batch stabilizes, and where each one's output goes.

Inputs are video files, folders (searched recursively) and list files
(``@list.txt``: one path a line, relative to the list file's folder; blank lines
and lines starting with ``#`` are skipped).  A folder's files are mirrored
under the output folder with their path relative to that folder; a file named
on its own goes to the top of the output folder.  Outputs that would share a
name (``a/x.mp4`` and ``a/x.mov``, two folders with the same layout, names
equal but for case) are told apart: by keeping the input's extension in the
name where that makes it unique (``x.mov.mp4``), else by a counter
(``x-2.mp4``), in the sorted order
of the inputs, so the same inputs always get the same outputs.
"""

from __future__ import annotations

import fnmatch
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Iterable, Sequence

from ..types import InputError

__all__ = ["VIDEO_PATTERNS", "BatchItem", "collect_inputs"]

#: file names a folder search takes when no ``include`` pattern is given
VIDEO_PATTERNS: tuple[str, ...] = tuple(
    f"*.{e}" for e in ("mp4", "mov", "mkv", "avi", "m4v", "webm", "mts", "m2ts", "ts", "mpg", "mpeg",
                       "wmv", "flv", "3gp", "mxf", "y4m"))


@dataclass(frozen=True)
class BatchItem:
    """One input of a batch: its absolute path, and its output's path relative
    to the output folder (POSIX form)."""

    source: str
    output: str


def _matches(rel: str, patterns: Sequence[str]) -> bool:
    """Whether the relative path ``rel`` (or its file name) matches one of the glob ``patterns``
    (case-insensitive)."""
    rel_l = rel.lower()
    name = rel_l.rsplit("/", 1)[-1]
    return any(fnmatch.fnmatchcase(rel_l, p.lower()) or fnmatch.fnmatchcase(name, p.lower()) for p in patterns)


def _walk(root: Path, include: Sequence[str], exclude: Sequence[str], skip: Path | None) -> Iterable[tuple[Path, str]]:
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        d = Path(dirpath)
        if skip is not None:
            dirnames[:] = [n for n in dirnames if (d / n).resolve() != skip]
        dirnames[:] = sorted(n for n in dirnames if not n.startswith("."))
        for n in sorted(filenames):
            if n.startswith("."):
                continue
            rel = (d / n).relative_to(root).as_posix()
            if _matches(rel, include) and not _matches(rel, exclude):
                yield d / n, rel


def _read_list(path: Path) -> list[Path]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read the list file {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise InputError(f"the list file {path} is not UTF-8 text") from None
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            p = Path(os.path.expanduser(line))
            out.append(p if p.is_absolute() else path.parent / p)
    return out


def _expand(args: Sequence[str]) -> list[Path]:
    paths: list[Path] = []
    for a in args:
        if a.startswith("@"):
            paths.extend(_read_list(Path(a[1:])))
        else:
            paths.append(Path(a))
    return paths


def collect_inputs(inputs: Sequence[str | os.PathLike], *, include: Sequence[str] = (),
                   exclude: Sequence[str] = (), container: str = "mp4",
                   out_dir: str | os.PathLike | None = None) -> list[BatchItem]:
    """The batch's inputs and their outputs, in a stable order, without duplicates.

    ``include`` / ``exclude`` are glob patterns matched against a file's path
    relative to the folder searched, or its name; they filter folder searches
    (``include`` defaults to :data:`VIDEO_PATTERNS`); files named directly or
    in a list are always taken.  ``out_dir`` is left out of folder searches.
    Every output ends in ``.{container}``.  A path that does not exist raises
    :class:`~steadyframe.types.InputError`; so does a batch with no input.
    """
    include = tuple(include) or VIDEO_PATTERNS
    skip = Path(out_dir).resolve() if out_dir is not None else None
    found: list[tuple[Path, str]] = []  # (source, wanted relative output stem path incl. source name)
    for p in _expand([os.fspath(a) for a in inputs]):
        if p.is_dir():
            if skip is not None and p.resolve() == skip:
                raise InputError(f"{p}: the output folder cannot be an input folder (outputs would replace inputs)")
            found.extend(_walk(p, include, exclude, skip))
        elif p.is_file():
            found.append((p, p.name))
        elif not p.exists():
            raise InputError(f"{p}: no such file or folder")
        else:
            raise InputError(f"{p}: not a regular file or folder")
    seen: set[str] = set()
    unique: list[tuple[str, str]] = []
    for src, rel in found:
        a = os.path.abspath(src)
        if a not in seen:
            seen.add(a)
            unique.append((a, rel))
    if not unique:
        raise InputError("no input video found (folders are searched for "
                         + (", ".join(include[:4]) + ", ..." if len(include) > 4 else ", ".join(include)) + ")")
    return _name_outputs(sorted(unique, key=lambda t: (t[1].lower(), t[0])), container)


def _name_outputs(items: list[tuple[str, str]], container: str) -> list[BatchItem]:
    """Give each (source, relative path) an output name no other one shares (case-insensitive)."""
    def stem_name(rel: str) -> str:
        p = PurePosixPath(rel)
        return str(p.with_name(p.stem + "." + container)) if p.suffix else rel + "." + container

    def full_name(rel: str) -> str:
        return rel + "." + container

    first = [stem_name(r) for _, r in items]
    counts: dict[str, int] = {}
    full_counts: dict[str, int] = {}
    for (_, rel), n in zip(items, first):
        counts[n.lower()] = counts.get(n.lower(), 0) + 1
        full_counts[full_name(rel).lower()] = full_counts.get(full_name(rel).lower(), 0) + 1
    taken: set[str] = set()
    out: list[BatchItem] = []
    for (src, rel), name in zip(items, first):
        # the input's extension is kept where it tells the colliding names apart
        if counts[name.lower()] > 1 and full_counts[full_name(rel).lower()] == 1:
            name = full_name(rel)
        candidate, k = name, 1
        while candidate.lower() in taken:
            k += 1
            p = PurePosixPath(name)
            candidate = str(p.with_name(f"{p.name[: -len(container) - 1]}-{k}.{container}"))
        taken.add(candidate.lower())
        out.append(BatchItem(src, candidate))
    return out
