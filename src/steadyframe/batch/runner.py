"""Run a batch on Dask distributed: a local cluster by default, or an existing one.

The client process (the one running ``steadyframe batch``) lists the inputs,
fingerprints them, submits one task per file and records each result in the
manifest as it arrives; the workers only read inputs and write outputs, so on a
cluster they need the package installed and the input and output folders on
shared storage at the same paths.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from ..types import SteadyframeError
from .inputs import BatchItem, collect_inputs
from .manifest import MANIFEST_NAME, Fingerprint, Manifest, fingerprint, settings_hash

__all__ = ["SchedulerError", "PlannedItem", "BatchResult", "plan_batch", "run_batch"]


class SchedulerError(SteadyframeError):
    """The Dask scheduler cannot be reached, or the local cluster cannot start."""


@dataclass
class PlannedItem:
    """An input, its output (relative to the output folder), its fingerprint
    (None where the file cannot be read) and whether a resumed batch skips it."""

    item: BatchItem
    fingerprint: Fingerprint | None
    skip: bool = False
    error: str | None = None


@dataclass
class BatchResult:
    """What one batch run did: counts, and the failures as (input, one-line error)."""

    out_dir: str
    manifest: str
    done: int = 0
    failed: int = 0
    skipped: int = 0
    frames: int = 0
    seconds: float = 0.0
    failures: list[tuple[str, str]] = field(default_factory=list)
    failed_before: int = 0


def plan_batch(inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *, preset: str = "default",
               options: dict[str, Any] | None = None, include: Sequence[str] = (), exclude: Sequence[str] = (),
               container: str = "mp4", resume: bool = False, measure: bool = False,
               retry_failed: bool = False) -> tuple[list[PlannedItem], str]:
    """The batch's items and its settings hash, writing nothing.

    With ``resume``, items the manifest in ``out_dir`` shows finished with the
    same fingerprint and settings are marked ``skip`` (those that failed too, unless
    ``retry_failed``).  Raises
    :class:`~steadyframe.types.InputError` (no inputs, a missing path) and
    :class:`~steadyframe.types.OptionError` (bad settings) before any work.
    """
    options = {k: v for k, v in (options or {}).items() if v is not None}
    digest = settings_hash(preset, options, {"container": container, "measure": measure})
    items = collect_inputs(inputs, include=include, exclude=exclude, container=container, out_dir=out_dir)
    planned = []
    for it in items:
        try:
            planned.append(PlannedItem(it, fingerprint(it.source)))
        except OSError as e:
            planned.append(PlannedItem(it, None, error=f"{it.source}: cannot read ({e.strerror or e})"))
    manifest_path = Path(out_dir) / MANIFEST_NAME
    if resume and manifest_path.is_file():
        with Manifest(out_dir, create=False) as m:
            for p in planned:
                if p.fingerprint is not None and m.is_finished(p.item.source, p.fingerprint, digest, out_dir,
                                                               failed=not retry_failed):
                    p.skip = True
    return planned, digest


def _quiet_dask_logs() -> None:
    """Dask's own progress messages (INFO) show only where diagnostics are on (``--verbose``);
    its errors always show."""
    import logging

    if logging.getLogger().getEffectiveLevel() > logging.INFO:
        for name in ("distributed", "distributed.batched"):
            logging.getLogger(name).setLevel(logging.ERROR if name == "distributed" else logging.CRITICAL)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, *,
                timeout: float = 10.0) -> Iterator[Any]:
    """A ``dask.distributed.Client``: connected to ``scheduler`` (an address such as
    ``tcp://host:8786``), or to a new local cluster on the loopback interface
    with ``workers`` worker processes (default: one per core), one thread each.
    The local cluster is shut down on the way out.  A scheduler that does not
    answer within ``timeout`` seconds raises :class:`SchedulerError`."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency of the package
        raise SchedulerError("steadyframe batch needs Dask distributed: pip install 'steadyframe[batch]'") from None
    if scheduler:
        _quiet_dask_logs()
        try:
            client = Client(scheduler, timeout=f"{timeout}s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler}: {str(e).splitlines()[0]}") from None
        try:
            yield client
        finally:
            client.close()
        return
    _quiet_dask_logs()
    n = workers or os.cpu_count() or 1
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=":0", silence_logs=40)
    except Exception as e:  # noqa: BLE001 - Dask raises many kinds here
        raise SchedulerError(f"cannot start a local Dask cluster of {n} workers: {str(e).splitlines()[0]}") from None
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


class _Progress:
    """Two bars on stderr: files finished, and frames written by the workers (from the events
    the tasks post while they run: a two-pass run's frames count as they are rendered)."""

    def __init__(self, total: int):
        from tqdm import tqdm

        self.files = tqdm(total=total, desc="   files", unit="file", file=sys.stderr, dynamic_ncols=True, position=0)
        self.frames = tqdm(desc="  frames", unit="frame", file=sys.stderr, dynamic_ncols=True, position=1)
        self._done: dict[tuple[str, str], int] = {}

    def on_event(self, event) -> None:
        """Handler of the frame events (``client.subscribe_topic``): ``(time, msg)`` or ``msg``."""
        msg = event[1] if isinstance(event, tuple) and len(event) == 2 else event
        if not isinstance(msg, dict):
            return
        if msg.get("stage") not in ("render", "stabilize"):  # the analysis pass writes nothing yet
            return
        key = (msg.get("source", ""), msg.get("stage", ""))
        done = int(msg.get("done") or 0)
        step = done - self._done.get(key, 0)
        if step > 0:
            self._done[key] = done
            self.frames.update(step)

    def file_done(self, frames: int, failed: int) -> None:
        self.files.update(1)
        self.files.set_postfix(frames=frames, failed=failed, refresh=False)

    def close(self) -> None:
        self.frames.close()
        self.files.close()


def _progress(total: int, quiet: bool) -> _Progress | None:
    if quiet or total == 0 or (not sys.stderr.isatty() and os.environ.get("STEADYFRAME_PROGRESS") != "1"):
        return None
    return _Progress(total)


def run_batch(inputs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *, preset: str = "default",
              options: dict[str, Any] | None = None, include: Sequence[str] = (), exclude: Sequence[str] = (),
              container: str = "mp4", resume: bool = False, measure: bool = False, retry_failed: bool = False,
              scheduler: str | None = None, workers: int | None = None, quiet: bool = True,
              split: int = 1, split_min_frames: int = 9000,
              on_result: Callable[[BatchItem, dict], None] | None = None) -> BatchResult:
    """Stabilize every input into ``out_dir``, one Dask task per file, recording
    each in the manifest (see :mod:`steadyframe.batch.manifest`) as it finishes.

    A file that fails is recorded with its one-line error and the batch goes
    on.  With ``resume``, files already finished with the same fingerprint and
    settings are skipped (failed ones too, unless ``retry_failed``).  On an interrupt (Ctrl-C) the submitted work is
    cancelled and everything finished so far stays recorded.  ``options`` are
    flat settings, as for :func:`steadyframe.stabilize`.  With ``split`` > 1,
    files of at least ``split_min_frames`` frames are cut into ``split``
    segments that several workers stabilize (see :mod:`steadyframe.batch.split`).
    """
    options = {k: v for k, v in (options or {}).items() if v is not None}
    planned, digest = plan_batch(inputs, out_dir, preset=preset, options=options, include=include,
                                 exclude=exclude, container=container, resume=resume, measure=measure,
                                 retry_failed=retry_failed)
    out = Path(out_dir)
    result = BatchResult(str(out), str(out / MANIFEST_NAME))
    t0 = time.perf_counter()
    with Manifest(out) as m:
        m.record_settings(digest, preset, options)
        todo = []
        for p in planned:
            if p.skip:
                result.skipped += 1
                row = m.get(p.item.source)
                if row is not None and row["status"] == "failed":
                    result.failed_before += 1
                    result.failures.append((p.item.source, row["error"] or ""))
            elif p.fingerprint is None:
                m.mark_pending(p.item.source, p.item.output, Fingerprint(0, 0, ""), digest)
                m.mark_finished(p.item.source, {"status": "failed", "error": p.error})
                result.failed += 1
                result.failures.append((p.item.source, p.error or ""))
            else:
                todo.append(p)
        if todo:
            _run_tasks(todo, out, m, digest, preset, options, measure, scheduler, workers, quiet, result, on_result,
                       split=split, split_min_frames=split_min_frames)
    result.seconds = round(time.perf_counter() - t0, 3)
    return result


def _run_tasks(todo, out: Path, m: Manifest, digest, preset, options, measure, scheduler, workers, quiet,
               result: BatchResult, on_result, *, split: int, split_min_frames: int) -> None:
    from dask.distributed import as_completed

    from .task import stabilize_file

    # a local cluster runs one single-threaded worker per core: OpenCV's own threads would oversubscribe it
    cv_threads = 1 if scheduler is None else None
    bar = _progress(len(todo), quiet)
    topic = f"steadyframe-frames-{os.getpid()}-{time.time_ns()}" if bar is not None else None
    with dask_client(scheduler, workers) as client:
        futures = {}
        if topic is not None:
            client.subscribe_topic(topic, bar.on_event)
        try:
            for p in todo:
                m.mark_pending(p.item.source, p.item.output, p.fingerprint, digest)
                f = client.submit(stabilize_file, p.item.source, str(out / p.item.output), preset, options,
                                  measure=measure, cv_threads=cv_threads, split=split,
                                  split_min_frames=split_min_frames, progress_topic=topic, pure=False,
                                  key=f"stabilize-{len(futures)}-{os.path.basename(p.item.source)}")
                futures[f] = p
            for f in as_completed(futures):
                p = futures[f]
                try:
                    res = f.result()
                except Exception as e:  # noqa: BLE001 - a worker that died on this file (KilledWorker ...)
                    res = {"status": "failed",
                           "error": f"the worker stopped while stabilizing this file ({type(e).__name__})"}
                m.mark_finished(p.item.source, res)
                if res["status"] == "done":
                    result.done += 1
                    result.frames += int(res.get("frames") or 0)
                else:
                    result.failed += 1
                    result.failures.append((p.item.source, res.get("error") or ""))
                if bar is not None:
                    bar.file_done(result.frames, result.failed)
                if on_result is not None:
                    on_result(p.item, res)
        except BaseException:
            client.cancel(list(futures))
            raise
        finally:
            if topic is not None:
                with contextlib.suppress(Exception):
                    client.unsubscribe_topic(topic)
            if bar is not None:
                bar.close()
