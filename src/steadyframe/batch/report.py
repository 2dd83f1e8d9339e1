"""The batch report: one HTML page and one CSV over a batch's manifest.

A row per recording: a middle frame before and after (JPEG thumbnails embedded
in the page), motion intensity, shake before and after, zoom and crop share,
frames, fallbacks, time, and the error of a failure.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import os
from pathlib import Path
from typing import Any

from ..types import OutputError
from .manifest import Manifest

__all__ = ["COLUMNS", "report_rows", "write_report"]

#: CSV columns (and the HTML table's, thumbnails aside), in order
COLUMNS: tuple[str, ...] = (
    "input", "output", "status", "error", "frames", "fallbacks", "seconds", "fps", "motion_intensity",
    "mean_displacement_px", "roughness_in_px", "roughness_out_px", "hf_jitter_in_px", "hf_jitter_out_px",
    "mean_zoom", "max_zoom", "cropped_pct_mean", "filled_pct_mean", "border", "channel")


def _border(preset: str, options_json: str) -> str | None:
    """The border policy the settings resolve to (None where they no longer resolve)."""
    from ..config import build_config

    try:
        return build_config(preset, **json.loads(options_json)).render.border
    except Exception:  # noqa: BLE001 - settings of an older version: the column stays empty
        return None


def _row(r, borders: dict[str, str | None]) -> dict[str, Any]:
    s = json.loads(r["summary"]) if r["summary"] else {}
    measured = s.get("roughness_out_px") is not None
    return {
        "input": r["input"], "output": r["output"], "status": r["status"], "error": r["error"] or "",
        "frames": r["frames"], "fallbacks": r["fallbacks"], "seconds": r["seconds"], "fps": s.get("fps"),
        "motion_intensity": s.get("motion_intensity"), "mean_displacement_px": s.get("mean_displacement_px"),
        # measured on the videos where the run measured its output, else estimated from the camera path
        "roughness_in_px": s.get("roughness_in_measured_px") if measured else s.get("roughness_in_px"),
        "roughness_out_px": s.get("roughness_out_px") if measured else s.get("path_roughness_out_px"),
        "hf_jitter_in_px": s.get("hf_jitter_in_px"), "hf_jitter_out_px": s.get("hf_jitter_out_px"),
        "mean_zoom": s.get("mean_zoom"), "max_zoom": s.get("max_zoom"),
        "cropped_pct_mean": s.get("cropped_pct_mean"), "filled_pct_mean": s.get("filled_pct_mean"),
        "border": borders.get(r["settings"]), "channel": s.get("channel"),
        "_thumb_in": r["thumb_in"], "_thumb_out": r["thumb_out"],
    }


def report_rows(out_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The report's rows (the :data:`COLUMNS` plus ``_thumb_in`` / ``_thumb_out`` JPEG bytes)
    from the manifest in ``out_dir``; :class:`~steadyframe.types.OutputError` where there is none."""
    with Manifest(out_dir, create=False) as m:
        borders = {h: _border(p, o) for h, p, o in m.settings()}
        return [_row(r, borders) for r in m.rows()]


def _img(data: bytes | None, alt: str) -> str:
    if not data:
        return '<span class="none">no frame</span>'
    return f'<img alt="{html.escape(alt)}" src="data:image/jpeg;base64,{base64.b64encode(data).decode()}">'


def _cell(v) -> str:
    return "" if v is None else html.escape(str(v))


_CSS = """body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:4px 6px;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}img{width:160px;display:block}
tr.failed td{background:#fff0f0}.none{color:#999}.err{color:#a00;max-width:28em}td.n{text-align:right}"""


def write_report(out_dir: str | os.PathLike, *, html_path: str | os.PathLike | None = None,
                 csv_path: str | os.PathLike | None = None) -> tuple[Path, Path]:
    """Write the batch report of ``out_dir`` (default ``report.html`` and ``report.csv`` there);
    return their paths."""
    out = Path(out_dir)
    rows = report_rows(out)
    hp = Path(html_path) if html_path else out / "report.html"
    cp = Path(csv_path) if csv_path else out / "report.csv"
    done = sum(r["status"] == "done" for r in rows)
    failed = sum(r["status"] == "failed" for r in rows)
    pending = len(rows) - done - failed
    frames = sum(int(r["frames"] or 0) for r in rows)
    head = ["recording", "before", "after", "status", "motion", "shake in → out (px/frame²)",
            "jitter in → out (px)", "border", "zoom mean / max", "cropped % / filled %", "frames", "fallbacks", "time (s)", "error"]
    body = []
    for r in rows:
        shake = "" if r["roughness_in_px"] is None else f"{r['roughness_in_px']} → {_cell(r['roughness_out_px'])}"
        jit = "" if r["hf_jitter_in_px"] is None else f"{r['hf_jitter_in_px']} → {_cell(r['hf_jitter_out_px'])}"
        zoom = "" if r["mean_zoom"] is None else f"{r['mean_zoom']} / {_cell(r['max_zoom'])}"
        cells = [f'<td title="{_cell(r["input"])}">{_cell(r["output"])}</td>',
                 f"<td>{_img(r['_thumb_in'], 'before')}</td>", f"<td>{_img(r['_thumb_out'], 'after')}</td>",
                 f"<td>{_cell(r['status'])}</td>", f"<td>{_cell(r['motion_intensity'])}</td>",
                 f'<td class="n">{_cell(shake)}</td>', f'<td class="n">{_cell(jit)}</td>',
                 f"<td>{_cell(r['border'])}</td>", f'<td class="n">{_cell(zoom)}</td>', f'<td class="n">{_cell(r["cropped_pct_mean"] if r["filled_pct_mean"] is None else r["filled_pct_mean"])}</td>',
                 f'<td class="n">{_cell(r["frames"])}</td>', f'<td class="n">{_cell(r["fallbacks"])}</td>',
                 f'<td class="n">{_cell(r["seconds"])}</td>', f'<td class="err">{_cell(r["error"])}</td>']
        body.append(f'<tr class="{_cell(r["status"])}">' + "".join(cells) + "</tr>")
    page = ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>steadyframe batch report</title>"
            f"<style>{_CSS}</style></head><body>\n<h1>Batch report</h1>\n"
            f"<p>{len(rows)} recordings: {done} stabilized, {failed} failed"
            + (f", {pending} not finished" if pending else "") + f"; {frames} frames.</p>\n"
            "<table><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr></thead><tbody>\n"
            + "\n".join(body) + "\n</tbody></table></body></html>\n")
    try:
        hp.write_text(page, encoding="utf-8")
        with open(cp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow(["" if r[c] is None else r[c] for c in COLUMNS])
    except OSError as e:
        raise OutputError(f"cannot write the batch report: {e.strerror or e}") from None
    return hp, cp
