"""Stabilize many recordings at once, on this machine or a Dask cluster.

:func:`run_batch` stabilizes every input (files, folders, list files) into an
output folder, one Dask task per file, with a resumable SQLite manifest;
:func:`write_report` writes an HTML page and a CSV over a batch;
:func:`stabilize_split` stabilizes one long clip on several workers.  The command
line is ``steadyframe batch`` (see ``docs/batch.md``).
"""

from __future__ import annotations

from .inputs import VIDEO_PATTERNS, BatchItem, collect_inputs
from .manifest import MANIFEST_NAME, Fingerprint, Manifest, fingerprint, settings_hash
from .report import write_report
from .runner import BatchResult, PlannedItem, SchedulerError, dask_client, plan_batch, run_batch
from .split import stabilize_split

__all__ = ["VIDEO_PATTERNS", "BatchItem", "collect_inputs", "MANIFEST_NAME", "Fingerprint", "Manifest",
           "fingerprint", "settings_hash", "write_report", "BatchResult", "PlannedItem", "SchedulerError",
           "dask_client", "plan_batch", "run_batch", "stabilize_split"]
