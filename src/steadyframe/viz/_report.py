"""Self-contained HTML report of an evaluation (``steadyframe evaluate --report DIR``).

One page, ``DIR/report.html``, with every picture inline as a base64 PNG (no
other file, no network): the summary table, per-frame inter-frame PSNR / SSIM /
MSE curves of the original and the stabilized video (as in the dual-channel
mine-rescue stabilizer's evaluation),
the stabilized-vs-original curves, SSIM histograms, motion per frame with the
intensity classes, the estimated camera paths (x, y, angle), the residual
jitter per frame when an ideal clip was given, and four-panel stills
(:func:`steadyframe.viz.four_panel`) of a few chosen frames.

Matplotlib is imported only here, and drawn through its Agg canvas (no pyplot
state, no display needed).
"""

from __future__ import annotations

import base64
import html
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from ..types import OutputError

__all__ = ["write_report", "report_html", "choose_stills"]

_ORIG = "#d62728"   # original (reference): red
_STAB = "#1f77b4"   # stabilized (video): blue


def _arr(values) -> np.ndarray:
    """List with None -> float array with NaN (matplotlib leaves gaps)."""
    return np.array([np.nan if v is None else float(v) for v in (values or [])], np.float64)


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figure(rows: int, height: float = 2.4, width: float = 10.0):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * rows), layout="constrained")
    axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
    return fig, axes


def _series(result: dict, clip: str, key: str) -> np.ndarray | None:
    pf = (result.get("per_frame") or {}).get(clip)
    return None if not pf else _arr(pf.get(key))


def _labels(result: dict) -> tuple[str, str]:
    if result.get("reference"):
        return "stabilized (video)", "original (reference)"
    return "video", ""


# --------------------------------------------------------------------------- figures

def _fig_interframe(result: dict) -> str:
    lv, lr = _labels(result)
    keys = [("interframe_psnr_db", "PSNR (dB)"), ("interframe_ssim", "SSIM"), ("interframe_mse", "MSE")]
    fig, axes = _figure(3)
    for ax, (key, label) in zip(axes, keys):
        for clip, name, color, lw in (("reference", lr, _ORIG, 1.0), ("video", lv, _STAB, 1.4)):
            y = _series(result, clip, key)
            if y is not None and y.size:
                ax.plot(np.arange(1, y.size + 1), y, color=color, lw=lw, label=name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("between consecutive frames (frames i-1, i); higher PSNR / SSIM and lower MSE = steadier")
    axes[-1].set_xlabel("frame i")
    return _png(fig)


def _fig_comparison(result: dict) -> str | None:
    pf = (result.get("per_frame") or {}).get("comparison")
    if not pf:
        return None
    keys = [("psnr_db", "PSNR (dB)"), ("ssim", "SSIM"), ("mse", "MSE")]
    fig, axes = _figure(3, height=2.0)
    for ax, (key, label) in zip(axes, keys):
        y = _arr(pf.get(key))
        ax.plot(np.arange(y.size), y, color="#2ca02c", lw=1.2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title("stabilized frame i vs original frame i (border fill of either excluded)")
    axes[-1].set_xlabel("frame i")
    return _png(fig)


def _fig_ssim_hist(result: dict) -> str:
    lv, lr = _labels(result)
    fig, axes = _figure(1, height=3.0, width=7.0)
    ax = axes[0]
    data = [(c, n, col) for c, n, col in (("reference", lr, _ORIG), ("video", lv, _STAB))
            if _series(result, c, "interframe_ssim") is not None]
    vals = [_series(result, c, "interframe_ssim") for c, _, _ in data]
    vals = [v[np.isfinite(v)] for v in vals]
    allv = np.concatenate(vals) if vals else np.zeros(0)
    lo = float(allv.min()) if allv.size else 0.0
    lo = min(lo, 0.99)
    bins = np.linspace(lo, 1.0, 31)
    for (c, name, color), v in zip(data, vals):
        ax.hist(v, bins=bins, color=color, alpha=0.55, label=f"{name} (mean {v.mean():.3f})" if v.size else name)
    ax.set_xlabel("inter-frame SSIM")
    ax.set_ylabel("frame pairs")
    ax.set_title("distribution of inter-frame SSIM (further right = steadier)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig)


def _fig_motion(result: dict) -> str:
    lv, lr = _labels(result)
    fig, axes = _figure(1, height=3.0)
    ax = axes[0]
    for clip, name, color, lw in (("reference", lr, _ORIG, 1.0), ("video", lv, _STAB, 1.4)):
        y = _series(result, clip, "displacement_px")
        if y is not None and y.size:
            ax.plot(np.arange(1, y.size + 1), y, color=color, lw=lw, label=name)
    top = max(4.0, ax.get_ylim()[1])
    for lo, hi, txt, col in ((0.0, 1.0, "low", "#2ca02c"), (1.0, 3.0, "medium", "#ffbf00"),
                             (3.0, top, "high", "#d62728")):
        ax.axhspan(lo, hi, color=col, alpha=0.08, lw=0)
        ax.text(1.005, (lo + min(hi, top)) / 2, txt, transform=ax.get_yaxis_transform(),
                ha="left", va="center", fontsize=7, color="0.3")
    ax.set_ylim(0, top)
    ax.set_ylabel("displacement (px)")
    ax.set_xlabel("frame i (motion from frame i-1)")
    ax.set_title("estimated inter-frame motion and the motion-intensity classes (low < 1 px <= medium < 3 px <= high)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig)


def _fig_trajectory(result: dict) -> str:
    lv, lr = _labels(result)
    keys = [("x_px", "x (px)"), ("y_px", "y (px)"), ("angle_deg", "angle (deg)")]
    fig, axes = _figure(3, height=2.1)
    for ax, (key, label) in zip(axes, keys):
        for clip, name, color, lw in (("reference", lr, _ORIG, 1.0), ("video", lv, _STAB, 1.6)):
            pf = (result.get("per_frame") or {}).get(clip)
            if pf:
                y = _arr(pf["trajectory"][key])
                ax.plot(np.arange(y.size), y, color=color, lw=lw, label=name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("estimated camera path (frame 0 -> frame i, about the frame centre)")
    axes[-1].set_xlabel("frame i")
    return _png(fig)


def _fig_jitter(result: dict) -> str | None:
    pj = (result.get("per_frame") or {}).get("residual_jitter")
    if not pj:
        return None
    lv, lr = _labels(result)
    fig, axes = _figure(1, height=3.0)
    ax = axes[0]
    for clip, name, color, lw in (("reference", lr, _ORIG, 1.0), ("video", lv, _STAB, 1.4)):
        if pj.get(clip):
            y = _arr(pj[clip])
            ax.plot(np.arange(y.size), y, color=color, lw=lw, label=name)
    ax.set_ylabel("residual jitter (px)")
    ax.set_xlabel("frame i")
    ax.set_title("high-frequency misalignment against the ideal (jitter-free) clip")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig)


# --------------------------------------------------------------------------- stills

def choose_stills(result: dict, count: int = 4) -> list[tuple[int, str]]:
    """Frames worth looking at: ``[(index, why), ...]`` sorted by index.

    The frame after the original's largest inter-frame motion, the frame of the
    stabilized video's lowest inter-frame PSNR, then frames evenly spaced over
    the clip until ``count`` are chosen.
    """
    n = int(result.get("frames") or 0)
    if n < 1 or count < 1:
        return []
    picks: dict[int, str] = {}
    d = _series(result, "reference", "displacement_px")
    if d is not None and np.isfinite(d).any():
        picks[int(np.nanargmax(d)) + 1] = "largest shake of the original"
    p = _series(result, "video", "interframe_psnr_db")
    if p is not None and np.isfinite(p).any():
        i = int(np.nanargmin(p)) + 1
        picks.setdefault(i, "lowest inter-frame PSNR of the stabilized video")
    for f in np.linspace(0.1, 0.9, max(count, 2)):
        if len(picks) >= count:
            break
        i = int(round(f * (n - 1)))
        picks.setdefault(i, f"{round(100 * f)} % into the clip")
    return sorted(list(picks.items())[:count])


def _read_at(path: str, indices: list[int]) -> dict[int, np.ndarray]:
    from ..io import open_source

    want, out = set(indices), {}
    if not want:
        return out
    with open_source(path) as src:
        for i, f in enumerate(src):
            if i in want:
                out[i] = f.image
            if i >= max(want):
                break
    return out


def _stills(result: dict, count: int) -> tuple[list[tuple[int, str, str]], str]:
    import cv2

    from ._panels import four_panel

    ref = (result.get("inputs") or {}).get("reference")
    vid = (result.get("inputs") or {}).get("video")
    if not ref or not vid:
        return [], "Four-panel stills compare each frame with its original: run with --reference."
    picks = choose_stills(result, count)
    idx = [i for i, _ in picks]
    try:
        fv, fr = _read_at(vid["path"], idx), _read_at(ref["path"], idx)
    except Exception as exc:  # the videos moved since the evaluation: report without stills
        return [], f"Stills unavailable: {html.escape(str(exc).splitlines()[0])}"
    out = []
    for i, why in picks:
        if i in fv and i in fr:
            panel = four_panel(fr[i], fv[i])
            ok, buf = cv2.imencode(".png", panel)
            if ok:
                out.append((i, why, base64.b64encode(buf.tobytes()).decode("ascii")))
    return out, ""


# --------------------------------------------------------------------------- page

def _f(v, spec=".3f", unit=""):
    if v is None:
        return '<span class="na">n/a</span>'
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str):
        return html.escape(v)
    if isinstance(v, int):
        return f"{v}{unit}"
    return f"{v:{spec}}{unit}"


def _summary_rows(result: dict) -> list[tuple[str, str, str]]:
    v, r = result["video"], result.get("reference")

    def both(getter, spec=".3f", unit=""):
        return _f(getter(v), spec, unit), (_f(getter(r), spec, unit) if r else "")

    def pct(x):
        return None if x is None else 100.0 * x

    rows = [
        ("ITF: mean inter-frame PSNR", *both(lambda c: c["itf_db"], ".2f", " dB")),
        ("ITF over the whole frame (border included)",
         *both(lambda c: c.get("itf_whole_frame_db"), ".2f", " dB")),
        ("roughness, measured on the frames",
         *both(lambda c: (c.get("output_motion") or {}).get("roughness_px"), ".3f", " px/frame²")),
        ("high-frequency jitter, measured on the frames",
         *both(lambda c: (c.get("output_motion") or {}).get("hf_jitter_px"), ".3f", " px")),
        ("inter-frame PSNR std", *both(lambda c: c["interframe"]["psnr_std_db"], ".2f", " dB")),
        ("inter-frame SSIM mean", *both(lambda c: c["interframe"]["ssim_mean"], ".4f")),
        ("inter-frame MSE mean", *both(lambda c: c["interframe"]["mse_mean"], ".1f")),
        ("mean inter-frame displacement", *both(lambda c: c["motion"]["mean_displacement_px"], ".2f", " px")),
        ("motion intensity (clip)", *both(lambda c: c["motion"]["intensity"])),
        ("motion intensity per 30-frame segment",
         *both(lambda c: " ".join(s or "n/a" for s in c["motion"]["segments"]))),
        ("motion pairs estimated / fallback",
         *both(lambda c: f"{c['motion']['estimated_pairs']} / {c['motion']['fallback_pairs']}")),
        ("Canny edge density mean", *both(lambda c: c["edge_density_mean"], ".4f")),
        ("Laplacian-variance sharpness mean", *both(lambda c: c["sharpness_mean"], ".1f")),
        ("border fill mean", *both(lambda c: pct(c["black_border_mean"]), ".2f", " %")),
        ("border fill max", *both(lambda c: pct(c["black_border_max"]), ".2f", " %")),
        ("RMSCD mean (consecutive frames)", *both(lambda c: c["registration"]["mean_rmscd"], ".2f")),
        ("RMSCD variability (std)", *both(lambda c: c["registration"]["variability"], ".2f")),
        ("registration reliability", *both(lambda c: c["registration"]["reliability"], ".3f")),
        ("textured", *both(lambda c: c["textured"])),
    ]
    return rows


def _table(headers, rows) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def report_html(result: dict, *, stills: int = 4, title: str | None = None) -> str:
    """The report page for an :func:`steadyframe.evaluate.evaluate` result, as one HTML string."""
    inputs = result.get("inputs") or {}
    vid, ref, ide = inputs.get("video") or {}, inputs.get("reference"), inputs.get("ideal")
    title = title or f"steadyframe evaluation: {Path(vid.get('path', 'video')).name}"
    lv, lr = _labels(result)
    parts = [f"<h1>{html.escape(title)}</h1>"]
    meta = [("video", vid.get("path")), ("reference (original)", ref and ref.get("path")),
            ("ideal (jitter-free)", ide and ide.get("path")),
            ("frames evaluated", str(result.get("frames"))),
            ("size", f"{vid.get('width')}x{vid.get('height')} at {vid.get('fps') or 0:.3g} fps"),
            ("evaluation time", f"{result.get('seconds')} s")]
    parts.append("<dl>" + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(str(v))}</dd>"
                                  for k, v in meta if v) + "</dl>")

    flags = result.get("flags") or []
    if flags:
        parts.append('<div class="flags"><h3>Flags</h3><ul>'
                     + "".join(f"<li>{html.escape(f)}</li>" for f in flags) + "</ul></div>")

    parts.append("<h2>Summary</h2>")
    headers = ["metric", lv] + ([lr] if ref else [])
    rows = [(html.escape(n), a) + ((b,) if ref else ()) for n, a, b in _summary_rows(result)]
    parts.append(_table(headers, rows))
    extra = []
    c = result.get("comparison")
    if c:
        extra += [("stabilized vs original: PSNR mean", _f(c["psnr_mean_db"], ".2f", " dB")),
                  ("stabilized vs original: SSIM mean", _f(c["ssim_mean"], ".4f")),
                  ("stabilized vs original: MSE mean", _f(c["mse_mean"], ".1f"))]
    b = result.get("bundled")
    if b:
        extra += [("cropping (1/scale, mean)", _f(b["cropping"])),
                  ("cropping (inscribed-rectangle area, mean)", _f(b["cropping_area"])),
                  ("distortion (min over frames)", _f(b["distortion"])),
                  ("distortion (mean)", _f(b["distortion_mean"])),
                  ("stability, translation", _f(b["stability_translation"])),
                  ("stability, rotation", _f(b["stability_rotation"])),
                  ("stability, mean of the two", _f(b["stability_mean"])),
                  ("stability, min of the two", _f(b["stability_min"])),
                  ("bundled-paths sampling", _f(b["sampling"]["description"]))]
    j = result.get("residual_jitter")
    if j:
        extra += [("residual jitter, stabilized (video)", _f(j["video_px"], ".3f", " px"))]
        if j.get("reference"):
            extra += [("residual jitter, original (reference)", _f(j["reference_px"], ".3f", " px")),
                      ("jitter removed", _f(j["removed_pct"], ".1f", " %"))]
    if extra:
        parts.append(_table(["measure", "value"], [(html.escape(n), v) for n, v in extra]))

    def img(b64, alt, cls="plot"):
        return f'<img class="{cls}" alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'

    parts.append("<h2>Inter-frame PSNR, SSIM and MSE per frame</h2>")
    parts.append(img(_fig_interframe(result), "inter-frame PSNR, SSIM and MSE curves"))
    comp = _fig_comparison(result)
    if comp:
        parts.append("<h2>Stabilized vs original, frame by frame</h2>")
        parts.append(img(comp, "stabilized vs original PSNR, SSIM and MSE"))
    parts.append("<h2>SSIM histogram</h2>")
    parts.append(img(_fig_ssim_hist(result), "inter-frame SSIM histograms"))
    parts.append("<h2>Motion per frame</h2>")
    parts.append(img(_fig_motion(result), "inter-frame displacement"))
    parts.append("<h2>Camera trajectory</h2>")
    parts.append(img(_fig_trajectory(result), "estimated camera path x, y, angle"))
    jit = _fig_jitter(result)
    if jit:
        parts.append("<h2>Residual jitter</h2>")
        parts.append(img(jit, "residual jitter per frame"))

    parts.append("<h2>Stills</h2>")
    shots, note = _stills(result, stills)
    if note:
        parts.append(f"<p>{note}</p>")
    if shots:
        parts.append("<p>Each still: original | stabilized on top, their Canny edge maps below.</p>")
        parts.append('<div class="stills">' + "".join(
            f'<figure>{img(b64, f"four-panel still of frame {i}", "still")}'
            f"<figcaption>frame {i}: {html.escape(why)}</figcaption></figure>"
            for i, why, b64 in shots) + "</div>")

    s = result.get("settings") or {}
    parts.append("<h2>How these were measured</h2><ul class=\"settings\">")
    for k in ("motion_estimator", "registration_criterion", "interframe_mask", "comparison_mask"):
        if s.get(k):
            parts.append(f"<li><b>{html.escape(k.replace('_', ' '))}</b>: {html.escape(str(s[k]))}</li>")
    parts.append(f"<li><b>PSNR cap</b>: {s.get('psnr_cap_db')} dB (identical frames)</li>")
    parts.append("<li>Definitions of every metric: docs/metrics.md.</li></ul>")

    css = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:24px auto;max-width:1000px;
color:#222;line-height:1.4;padding:0 12px}
h1{font-size:1.5em;margin-bottom:.3em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
dl{display:grid;grid-template-columns:max-content 1fr;gap:2px 16px;font-size:.9em}dt{color:#666}dd{margin:0}
table{border-collapse:collapse;margin:10px 0;font-size:.9em;min-width:60%}
th,td{border:1px solid #ddd;padding:4px 10px;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}tbody tr:nth-child(even){background:#fafafa}
.na{color:#999}.flags{background:#fff6e0;border:1px solid #f0c36d;padding:4px 14px;margin:12px 0}
.flags h3{margin:.4em 0;font-size:1em}img.plot{max-width:100%;display:block}
.stills{display:grid;grid-template-columns:1fr 1fr;gap:12px}figure{margin:0}
img.still{width:100%;display:block;border:1px solid #ccc}figcaption{font-size:.85em;color:#555}
.settings{font-size:.85em;color:#444}
"""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{css}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def write_report(result: dict, folder: str | os.PathLike, *, stills: int = 4,
                 title: str | None = None) -> str:
    """Write ``folder/report.html`` for an evaluation result; return its path.

    ``result`` is the dict :func:`steadyframe.evaluate.evaluate` returns (or its
    JSON read back). The stills are read again from the video files named in
    ``result["inputs"]``; when they cannot be read the page says so and has no
    stills.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create report folder {folder}: {e.strerror or e}") from None
    page = report_html(result, stills=stills, title=title)
    path = folder / "report.html"
    tmp = None
    try:
        # a fresh, exclusively created temporary name (never follows a planted link),
        # renamed over the report only once complete
        fd, tmp = tempfile.mkstemp(prefix=".report.", suffix=".html.part", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(page)
        mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
        tmp = None
    except OSError as e:
        raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    return str(path)


def _umask() -> int:
    """The process umask, read without changing it (other threads may be creating files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    return 0o022
