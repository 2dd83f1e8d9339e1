"""Video outputs fed from a background thread, written atomically."""

from __future__ import annotations

from typing import Callable

from ._threads import BackgroundWriter
from .io import VideoSink

__all__ = ["ThreadedVideo"]


class ThreadedVideo:
    """One or more :class:`~steadyframe.io.VideoSink` fed by ``write(item)`` in a writer thread.

    ``submit`` hands an item to the thread (blocking when ``depth`` are
    pending); ``close`` waits for the thread and finishes every sink; if
    anything fails, or the ``with`` block raises, every sink is aborted so that
    no existing file is replaced by a partial one.
    """

    def __init__(self, sinks: list[VideoSink], write: Callable[[object], None], *, depth: int = 6):
        self.sinks = [s for s in sinks if s is not None]
        self._writer = BackgroundWriter(write, depth=depth)
        self._open = True
        self.submitted = 0

    def submit(self, item) -> None:
        self._writer.submit(item)
        self.submitted += 1

    def close(self) -> None:
        """Wait for every item to be written, then finish the files (atomic rename)."""
        if not self._open:
            return
        self._open = False
        try:
            self._writer.close()
        except BaseException:
            for s in self.sinks:
                s.abort()
            raise
        for s in self.sinks:
            s.close()

    def abort(self) -> None:
        """Drop everything: no file is written, no temporary is left."""
        if not self._open:
            return
        self._open = False
        try:
            self._writer.close()
        except BaseException:  # noqa: BLE001 - aborting anyway
            pass
        for s in self.sinks:
            s.abort()

    def __enter__(self) -> "ThreadedVideo":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
