"""Small threading helpers that overlap decoding, warping and encoding.

PyAV releases the GIL while it decodes and encodes, and OpenCV while it warps,
so running the reader and the writer in their own threads uses both cores.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar("T")

__all__ = ["prefetch", "BackgroundWriter"]

_END = object()


class _Failure:
    def __init__(self, exc: BaseException):
        self.exc = exc


def prefetch(items: Iterable[T], depth: int = 8) -> Iterator[T]:
    """Iterate ``items`` in a background thread, ``depth`` items ahead.

    Exceptions raised by the producer are re-raised in the consumer.  Closing
    the returned generator early stops the producer.
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def run():
        try:
            for it in items:
                while not stop.is_set():
                    try:
                        q.put(it, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            q.put(_Failure(exc))

    th = threading.Thread(target=run, name="sf-prefetch", daemon=True)
    th.start()
    try:
        while True:
            it = q.get()
            if it is _END:
                return
            if isinstance(it, _Failure):
                raise it.exc
            yield it
    finally:
        stop.set()
        th.join(timeout=5)


class BackgroundWriter:
    """Calls ``write(item)`` for each submitted item in a background thread.

    ``submit`` blocks when ``depth`` items are pending; an exception raised by
    ``write`` is re-raised by the next ``submit`` or by ``close``.
    """

    def __init__(self, write: Callable[[object], None], depth: int = 8):
        self._write = write
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._exc: BaseException | None = None
        self._th = threading.Thread(target=self._run, name="sf-writer", daemon=True)
        self._th.start()

    def _run(self):
        while True:
            it = self._q.get()
            if it is _END:
                return
            if self._exc is not None:
                continue
            try:
                self._write(it)
            except BaseException as exc:  # noqa: BLE001
                self._exc = exc

    def submit(self, item) -> None:
        if self._exc is not None:
            raise self._exc
        self._q.put(item)

    def close(self) -> None:
        self._q.put(_END)
        self._th.join()
        if self._exc is not None:
            raise self._exc
