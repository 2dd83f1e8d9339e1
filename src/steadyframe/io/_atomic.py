"""Writing a file all at once or not at all: :func:`atomic_path`, :func:`new_file_mode`."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from ..types import OutputError

__all__ = ["atomic_path", "new_file_mode", "current_umask"]


def current_umask() -> int:
    """The process umask, read without changing it where the system allows
    (``/proc/self/status``); else by setting and restoring it."""
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode(path) -> int:
    """The permission bits a plain ``open(path, "w")`` would leave on ``path``:
    the existing file's own, else 0666 less the umask."""
    try:
        return os.stat(path).st_mode & 0o7777
    except OSError:
        return 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_path(path, what: str = "output") -> Iterator[Path]:
    """Yield a fresh temporary path next to ``path``; on success it replaces ``path``.

    The temporary file is created (exclusively, never through a link) in the
    folder of ``path`` with a hidden ``.<name>.<random>.part<ext>`` name that
    keeps the extension, so libraries choosing a format by extension (e.g.
    ``savefig``) still do.  Write to it, or replace it, inside the block.
    When the block ends normally the file gets the mode :func:`new_file_mode`
    gives and is renamed onto ``path``; when it raises (or the rename fails)
    it is removed and ``path`` is left as it was.

    Raises
    ------
    OutputError
        One line naming ``what`` and ``path`` when the temporary file cannot
        be created or renamed, or the block left no file behind.
    """
    p = Path(os.fspath(path))
    try:
        fd, tmp = tempfile.mkstemp(dir=p.parent if str(p.parent) else ".", prefix=f".{p.stem}.",
                                   suffix=f".part{p.suffix}")
    except OSError as e:
        raise OutputError(f"cannot write {what} {p}: {e.strerror or e}") from None
    try:
        os.close(fd)
        yield Path(tmp)
        if not os.path.isfile(tmp):
            raise OutputError(f"cannot write {what} {p}: nothing was written")
        try:
            os.chmod(tmp, new_file_mode(p))
            os.replace(tmp, p)
        except OSError as e:
            raise OutputError(f"cannot write {what} {p}: {e.strerror or e}") from None
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass
