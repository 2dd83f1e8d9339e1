"""A fixed set of threads that run the server's blocking calls, with a bounded queue."""

from __future__ import annotations

import asyncio
import queue
import threading

__all__ = ["Busy", "Workers"]


class Busy(Exception):
    """More blocking calls are waiting than the queue allows."""


def _resolve(fut: asyncio.Future, ok: bool, value) -> None:
    if fut.cancelled():
        return
    if ok:
        fut.set_result(value)
    else:
        fut.set_exception(value)


class Workers:
    """``n`` threads, started at once and kept until :meth:`close`; the thread count never varies.

    :meth:`call` (from the event loop) runs a blocking function on one of them;
    it raises :class:`Busy` when ``max_waiting`` calls are already queued.
    """

    def __init__(self, n: int, name: str, max_waiting: int = 16):
        self.max_waiting = max_waiting
        self._q: queue.Queue = queue.Queue()
        self._threads = [threading.Thread(target=self._run, name=f"{name}-{i}", daemon=True) for i in range(n)]
        for t in self._threads:
            t.start()

    async def call(self, fn, *args):
        if self._q.qsize() >= self.max_waiting:
            raise Busy()
        loop = asyncio.get_running_loop()
        fut = loop.create_future()
        self._q.put((fn, args, fut, loop))
        return await fut

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            fn, args, fut, loop = item
            try:
                value, ok = fn(*args), True
            except BaseException as exc:  # handed to the awaiting coroutine
                value, ok = exc, False
            try:
                loop.call_soon_threadsafe(_resolve, fut, ok, value)
            except RuntimeError:  # the loop has closed: nobody is waiting any more
                pass

    def close(self, timeout: float = 5.0) -> None:
        for _ in self._threads:
            self._q.put(None)
        for t in self._threads:
            t.join(timeout)
