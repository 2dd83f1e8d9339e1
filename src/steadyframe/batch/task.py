"""The work a batch worker does for one input: stabilize it, never raise.

:func:`stabilize_file` runs in a Dask worker process (it imports only what it
needs, so a worker needs just the installed package and access to the files).
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any

__all__ = ["stabilize_file", "middle_frame_jpeg"]

_THUMB_WIDTH = 240


def middle_frame_jpeg(path: str | os.PathLike, width: int = _THUMB_WIDTH) -> bytes | None:
    """A JPEG of the middle frame of the video at ``path``, ``width`` pixels wide,
    or None where it cannot be read (never raises)."""
    try:
        import cv2

        cap = cv2.VideoCapture(os.fspath(path))
        try:
            if not cap.isOpened():
                return None
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            if n > 1:
                cap.set(cv2.CAP_PROP_POS_FRAMES, n // 2)
            ok, frame = cap.read()
            if not ok and n > 1:  # a stream whose seek fails: the first frame is better than none
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, frame = cap.read()
        finally:
            cap.release()
        if not ok or frame is None:
            return None
        h, w = frame.shape[:2]
        if w > width:
            frame = cv2.resize(frame, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 80])
        return buf.tobytes() if ok else None
    except Exception:  # noqa: BLE001 - a thumbnail is a nicety; the batch goes on without it
        return None


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    msg = text[0] if text else ""
    from ..types import SteadyframeError

    if isinstance(exc, SteadyframeError):
        return msg or type(exc).__name__
    return f"internal error: {type(exc).__name__}: {msg}" if msg else f"internal error: {type(exc).__name__}"


def _split_summary(source: str, output: str, preset: str, options: dict[str, Any], segments: int,
                   min_frames: int) -> dict[str, Any] | None:
    """The summary of ``source`` stabilized in ``segments`` pieces on the cluster this task
    runs on, or None where it is shorter than ``min_frames`` (or not a file that can be cut)."""
    from ..io import probe

    info = probe(source)
    if info.rotation or not os.path.isfile(source):
        return None
    n = info.frame_count
    if n is None:  # the container does not say: count the packets
        from .split import index_clip

        n = len(index_clip(source).pts)
    if n < min_frames:
        return None
    from dask.distributed import worker_client

    from .split import stabilize_split

    with worker_client() as client:  # leaves this worker's thread free while the segments run
        s = stabilize_split(source, output, client, segments=segments, preset=preset, **options)
    s.pop("plan", None)
    return s


def _frame_reporter(topic: str | None, source: str):
    """A ``progress(stage, done, total)`` callback that posts the frames done on this file to
    the Dask event ``topic`` (at most about 4 times a second), or None without a topic or a worker."""
    if topic is None:
        return None
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None
    last = [0.0]

    def progress(stage: str, done: int, total) -> None:
        now = time.monotonic()
        if now - last[0] >= 0.25 or (total and done >= total):
            last[0] = now
            worker.log_event(topic, {"source": source, "stage": stage, "done": int(done),
                                     "total": int(total) if total else None})

    return progress


def stabilize_file(source: str, output: str, preset: str, options: dict[str, Any], *,
                   measure: bool = False, thumbnails: bool = True, cv_threads: int | None = None,
                   split: int = 1, split_min_frames: int = 0, progress_topic: str | None = None) -> dict[str, Any]:
    """Stabilize ``source`` into ``output`` (creating its folder) with
    :func:`steadyframe.stabilize`; return what the manifest records.

    The result has ``status`` (``"done"`` or ``"failed"``), ``error`` (one line,
    failures only), ``frames``, ``fallbacks``, ``summary`` (the run summary),
    ``started`` / ``finished`` (Unix time), ``seconds``, ``worker`` (host and
    process) and ``thumb_in`` / ``thumb_out`` (JPEG bytes or None).  Any error
    of this input is caught and reported in the result, so one bad file cannot
    stop a batch.  ``cv_threads`` sets OpenCV's thread count in this worker
    process (1 where a machine runs one worker per core).  With ``split`` > 1
    a clip of at least ``split_min_frames`` frames is cut into that many
    segments stabilized on the cluster's workers
    (:func:`steadyframe.batch.split.stabilize_split`; this must then run in a
    Dask task).  With ``progress_topic``, the frames done are posted to that
    Dask event topic as ``{"source", "stage", "done", "total"}``.
    """
    started = time.time()
    res: dict[str, Any] = {"started": started, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        if cv_threads is not None:
            import cv2

            cv2.setNumThreads(int(cv_threads))
        from ..api import stabilize

        Path(output).parent.mkdir(parents=True, exist_ok=True)
        options = {k: v for k, v in options.items() if v is not None}
        s = _split_summary(source, output, preset, options, split, split_min_frames) if split > 1 else None
        if s is None:
            s = dict(stabilize(source, output, preset=preset, measure=measure,
                               progress=_frame_reporter(progress_topic, source), **options).summary)
        res.update(status="done", error=None, summary=s, frames=s.get("frames"), fallbacks=s.get("fell_back"))
    except Exception as exc:  # noqa: BLE001 - failure isolation: recorded, never raised
        res.update(status="failed", error=_one_line(exc), summary=None, frames=None, fallbacks=None)
    res["finished"] = time.time()
    res["seconds"] = round(res["finished"] - started, 3)
    if thumbnails:
        res["thumb_in"] = middle_frame_jpeg(source)
        res["thumb_out"] = middle_frame_jpeg(output) if res["status"] == "done" else None
    return res
