"""Checking every output of a run before any work starts: :func:`check_outputs`."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Iterable, Mapping

from ..types import OutputError
from ._sources import IMAGE_EXTENSIONS
from ._writer import CODECS, _codec_key

__all__ = ["check_outputs", "check_target", "OUTPUT_KINDS"]

#: Output kinds :func:`check_outputs` knows, with the name used in messages and
#: the extensions allowed (None: a video, extensions from its codec).
OUTPUT_KINDS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "video": ("output video", None),
    "panels": ("panels video", None),
    "plot": ("plot", (".png", ".pdf", ".svg")),
    "transforms": ("transforms log", (".jsonl", ".json", ".csv")),
}


def _is_path(x) -> bool:
    return isinstance(x, (str, os.PathLike)) and "://" not in os.fspath(x)


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (same resolved path, or one file through links)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_target(out, what: str = "output") -> Path:
    """Check that a file can be created at ``out``; return it as an absolute path.

    Raises OutputError (one line naming ``what`` and ``out``) when ``out`` is
    a directory or an existing non-regular file (device, pipe), or its folder
    is missing, not a folder or not writable.
    """
    p = Path(os.fspath(out)).expanduser()
    ap = Path(os.path.abspath(p))
    try:
        st = os.stat(ap)
    except (FileNotFoundError, NotADirectoryError):
        st = None
    except OSError as e:
        raise OutputError(f"cannot write {what} {out}: {e.strerror or e}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} {out} is a directory, expected a file name")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{what} {out} exists and is not a regular file")
    parent = ap.parent
    if not parent.exists():
        raise OutputError(f"cannot write {what} {out}: directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"cannot write {what} {out}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {what} {out}: directory {parent} is not writable")
    return ap


def check_outputs(inputs, outputs: Mapping[str, "str | os.PathLike | None"], *,
                  codec: str = "h264", panels_codec: str | None = None) -> dict[str, Path]:
    """Check every output path of a run before any work starts.

    Parameters
    ----------
    inputs : path, camera index, URL, or a sequence of them
        What the run reads (the source video, a transforms log it re-renders
        from ...).  No output may be one of them.  Camera indices, URLs and
        None are ignored.
    outputs : mapping of kind -> path or None
        Kinds: ``"video"`` (extension by ``codec``: .mp4 .mov .mkv .m4v for
        h264, see ``CODECS``), ``"panels"`` (a video, extension by
        ``panels_codec``), ``"plot"`` (.png .pdf .svg), ``"transforms"``
        (.jsonl .json .csv).  None entries are skipped.
    codec : str
        Codec of the output video.
    panels_codec : str, optional
        Codec of the panels video; default ffv1 when ``codec`` is ffv1, else
        h264 (what the renderer uses).

    Returns
    -------
    dict of kind -> pathlib.Path
        The given (non-None) outputs as absolute paths.

    Raises
    ------
    OutputError
        One line naming the output: its folder is missing or not writable,
        it is a directory or a device, its extension does not fit its kind,
        it is the same file as an input, it is an image written into an
        input image folder, or two outputs are the same file.
    OptionError
        ``codec`` or ``panels_codec`` is unknown.
    ValueError
        An unknown kind (a programming error, not a user's).
    """
    key = _codec_key(codec)
    pkey = _codec_key(panels_codec) if panels_codec is not None else ("ffv1" if key == "ffv1" else "h264")
    if inputs is None or _is_path(inputs) or not isinstance(inputs, Iterable):
        inputs = [inputs]
    ins = [Path(os.path.abspath(Path(os.fspath(i)).expanduser())) for i in inputs if _is_path(i)]
    checked: dict[str, Path] = {}
    for kind, out in outputs.items():
        if out is None:
            continue
        if kind not in OUTPUT_KINDS:
            raise ValueError(f"unknown output kind {kind!r} (known: {', '.join(OUTPUT_KINDS)})")
        what, exts = OUTPUT_KINDS[kind]
        ap = check_target(out, what)
        for i in ins:
            if _same_file(ap, i):
                raise OutputError(f"{what} {out} is the same file as the input {i}; choose another path")
            if ap.suffix.lower() in IMAGE_EXTENSIONS and i.is_dir() and _same_file(ap.parent, i):
                raise OutputError(f"{what} {out} would become a frame of the input image folder {i}; "
                                  f"write it elsewhere")
        if exts is None:
            c = key if kind == "video" else pkey
            exts, fits = CODECS[c].extensions, f"codec {c}"
        else:
            fits = f"a {what}"
        ext = ap.suffix.lower()
        if ext not in exts:
            raise OutputError(f"{what} {out}: extension {ext or '(none)'} does not fit {fits} "
                              f"(use {', '.join(exts)})")
        for other, op in checked.items():
            if _same_file(ap, op):
                raise OutputError(f"{what} {out} and {OUTPUT_KINDS[other][0]} {outputs[other]} are the same file; "
                                  f"give each output its own path")
        checked[kind] = ap
    return checked
