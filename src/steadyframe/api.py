"""Public entry points: :func:`stabilize` for files, :class:`Stabilizer` for frames."""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from . import pipeline
from ._threads import BackgroundWriter, prefetch
from .config import Config, build_config
from .io import VideoSink, check_output_path, open_source
from .transforms_log import read_log, write_log
from .types import FrameReport, InputError, OutputError

__all__ = ["stabilize", "RunResult", "Stabilizer", "make_stabilizer"]

Progress = Callable[[str, int, "int | None"], None]


@dataclass
class RunResult:
    """What :func:`stabilize` did.

    Attributes
    ----------
    summary : dict
        Frames, fps, mean inliers, fallbacks, motion-intensity class ... (the
        document ``steadyframe stabilize --json`` prints).
    reports : list of FrameReport
        One per input frame.
    plan : pipeline.PathPlan
        Trajectory, smoothed path, corrections, zoom.
    outputs : dict
        Paths written, by kind (``video``, ``transforms``, ``panels``, ``plot``).
    config : Config
    """

    summary: dict
    reports: list[FrameReport]
    plan: pipeline.PathPlan
    outputs: dict[str, str] = field(default_factory=dict)
    config: Config | None = None


def _check_side_output(path, src, what: str) -> None:
    if path is None:
        return
    p = Path(path)
    if not p.parent.exists() or not os.access(p.parent, os.W_OK):
        raise OutputError(f"cannot write {what} {p}: directory {p.parent} does not exist or is not writable")
    if Path(src).exists() and p.exists() and os.path.samefile(p, src):
        raise OutputError(f"{what} {p} is the input file")


def stabilize(src: str | os.PathLike, dst: str | os.PathLike, *, preset: str = "default",
              transforms: str | os.PathLike | None = None,
              panels: str | os.PathLike | None = None,
              plot: str | os.PathLike | None = None,
              from_transforms: str | os.PathLike | None = None,
              progress: Progress | None = None,
              config: Config | None = None,
              **options: Any) -> RunResult:
    """Stabilize the video ``src`` into ``dst``.

    Parameters
    ----------
    src, dst : path
        Input video (anything FFmpeg reads, or an image folder) and output
        video (``.mp4``/``.mov``/``.mkv``; codec from ``codec=``).
    preset : {"default", "mine", "uav", "handheld", "realtime"}
    transforms : path, optional
        Write the transforms log here (``.jsonl`` or ``.csv``).
    panels : path, optional
        Write the four-panel comparison video here.
    plot : path, optional
        Write the trajectory plot (PNG) here.
    from_transforms : path, optional
        Skip analysis: take the raw motions from this transforms log and
        re-smooth / re-render with the current settings.
    progress : callable, optional
        Called as ``progress(stage, done, total)``; stage is ``"analyze"`` or
        ``"render"`` (two passes), or ``"stabilize"`` (one pass).
    config : Config, optional
        Full settings; when given, ``preset`` and ``options`` are ignored.
    **options
        Flat settings (see :func:`steadyframe.config.flat_options`), e.g.
        ``channel="orb"``, ``model="affine"``, ``smoother="kalman"``,
        ``radius=20``, ``border="crop"``.

    Returns
    -------
    RunResult

    Raises
    ------
    InputError, OutputError, OptionError
        With a one-line message; an existing ``dst`` is left untouched.
    """
    cfg = config if config is not None else build_config(preset, **options)
    progress = progress or pipeline._no_progress
    check_output_path(dst, src, codec=cfg.render.codec)
    for p, what in ((transforms, "transforms log"), (panels, "panels video"), (plot, "plot")):
        _check_side_output(p, src, what)
    for p in (transforms, panels, plot):
        if p is not None and Path(p).resolve() == Path(dst).resolve():
            raise OutputError(f"{p} is given as two different outputs")
    t0 = time.perf_counter()
    with open_source(src) as source:
        size = (source.width, source.height)
        info = {"source": str(src), "width": size[0], "height": size[1], "fps": source.fps,
                "frames": source.frame_count}
        meta = dict(total=source.frame_count, fps=source.fps, time_base=source.time_base,
                    audio=source.has_audio and cfg.render.keep_audio)
        if from_transforms is None and _one_pass_lookahead(cfg) is not None:
            reports, plan, n_out = _run_one_pass(source, src, dst, panels, cfg, size, meta, progress)
            decode_errors = list(source.decode_errors)
        else:
            if from_transforms is not None:
                reports = read_log(from_transforms).reports
                total = meta["total"]
                if total is not None and abs(len(reports) - total) > 1:
                    raise InputError(f"transforms log {from_transforms} has {len(reports)} frames but {src} has {total}")
            else:
                reports = pipeline.analyze_frames(prefetch(source.frames(planes=True)), cfg, size, progress=progress,
                                                  total=meta["total"])
            decode_errors = list(source.decode_errors)
            if not reports:
                raise InputError(f"{src} has no video frames")
            motions = np.stack([r.motion for r in reports[1:]]) if len(reports) > 1 else np.zeros((0, 3, 3))
            plan = pipeline.plan_path(motions, size, cfg)
            with open_source(src) as again:
                last = len(plan.correction) - 1
                # a decoder that yields more frames on the second pass reuses the last correction
                pairs = ((fr, plan.correction[min(i, last)])
                         for i, fr in enumerate(prefetch(again.frames(planes=True))))
                n_out = _render(again, dst, panels, pairs, cfg, size, meta, progress)
    seconds = time.perf_counter() - t0
    summary = pipeline.summarize(reports, plan, size, seconds=seconds, channel=cfg.channel.name)
    summary["passes"] = 1 if (from_transforms is None and _one_pass_lookahead(cfg) is not None) else 2
    summary["frames_out"] = n_out
    summary["size"] = f"{size[0]}x{size[1]}"
    summary["output"] = str(dst)
    if decode_errors:
        summary["decode_errors"] = decode_errors
    outputs = {"video": str(dst)}
    if transforms is not None:
        header = dict(info, config=cfg.to_dict())
        write_log(transforms, pipeline.make_log(reports, plan, header, summary))
        outputs["transforms"] = str(transforms)
    if panels is not None:
        outputs["panels"] = str(panels)
    if plot is not None:
        from .viz import plot_trajectory

        plot_trajectory(plan.trajectory, plan.smoothed, size, plot, fps=meta["fps"],
                        title=f"{Path(src).name}: raw vs smoothed ({cfg.smooth.method}, radius {cfg.smooth.radius})")
        outputs["plot"] = str(plot)
    summary["outputs"] = outputs
    return RunResult(summary, reports, plan, outputs, cfg)


def _one_pass_lookahead(cfg: Config) -> int | None:
    """Lookahead of a single-pass run that gives the same result as two passes, or None.

    Window smoothers (finite ``lag``) need only ``lag`` future frames, so an
    offline run buffers that many frames instead of decoding the file twice;
    an explicit ``lookahead`` is a causal run.  Recursive or global smoothers
    (kalman, l1) and whole-clip crop zooms need the two-pass path.
    """
    if cfg.render.border in ("crop", "adaptive"):
        return None
    if cfg.smooth.lookahead is not None:
        return cfg.smooth.lookahead
    from .smoothing import make_smoother

    return make_smoother(cfg.smooth).lag


def _run_one_pass(source, src, dst, panels, cfg: Config, size, meta, progress):
    """Decode once: analyze, smooth with a bounded lookahead and render in one stream.

    Three threads share the work: decoding and analysis-frame preparation, then
    features + fit + smoothing (this thread), then warping and encoding.
    """
    lookahead = _one_pass_lookahead(cfg)
    stab = pipeline.Stabilizer(replace(cfg, smooth=replace(cfg.smooth, lookahead=lookahead)), render=False)
    pending: deque = deque()
    C, S, W, Z = [], [], [], []

    def decoded():
        for fr in source.frames(planes=True):
            luma = fr.luma
            yield fr, luma, stab.prepare(luma)

    def corrected():
        def ready():
            for fr, luma, gray in prefetch(decoded()):
                pending.append(fr)
                yield from stab.push(luma, fr.time, gray=gray)
            yield from stab.flush()

        for out in ready():
            C.append(out.trajectory)
            S.append(out.smoothed)
            W.append(out.correction)
            Z.append(out.zoom)
            yield pending.popleft(), out.correction

    n_out = _render(source, dst, panels, corrected(), cfg, size, meta, progress, stage="stabilize")
    if not stab.reports:
        raise InputError(f"{src} has no video frames")
    plan = pipeline.PathPlan(np.stack(C), np.stack(S), np.stack(W), np.asarray(Z, dtype=np.float64))
    return stab.reports, plan, n_out


def _render(source, dst, panels, frames, cfg: Config, size, meta, progress, stage="render") -> int:
    """Warp and encode ``(source_frame, correction)`` pairs; returns frames written.

    Warping runs in the writer thread, beside the encoder.  Both outputs are
    written atomically: on any exception neither replaces an existing file.
    """
    from .viz import four_panel

    w, h = size
    border = pipeline._render_border(cfg.render.border)
    sink_kw = dict(width=w, height=h, fps=meta["fps"], time_base=meta["time_base"], codec=cfg.render.codec,
                   crf=cfg.render.crf, preset=cfg.render.preset)
    n = 0
    audio_from = str(source.path) if meta["audio"] else None
    with VideoSink(dst, audio_from=audio_from, **sink_kw) as sink:
        panel_sink = VideoSink(panels, **dict(sink_kw, codec="ffv1" if cfg.render.codec == "ffv1" else "h264")) \
            if panels else None
        try:
            def write(item):
                fr, correction = item
                img, is_planes = pipeline.warp_picture(fr, correction, border, planes=sink.takes_i420)
                if is_planes:
                    sink.write_i420(img, pts=fr.pts)
                    img = cv2.cvtColor(img, cv2.COLOR_YUV2BGR_I420) if panel_sink is not None else None
                else:
                    sink.write(img, pts=fr.pts)
                if panel_sink is not None:
                    panel_sink.write(four_panel(fr.image, img), pts=fr.pts)

            writer = BackgroundWriter(write, depth=6)
            try:
                for item in frames:
                    writer.submit(item)
                    n += 1
                    progress(stage, n, meta["total"])
            finally:
                writer.close()
        except BaseException:
            if panel_sink is not None:
                panel_sink.abort()
            raise
        if panel_sink is not None:
            panel_sink.close()
    return n


class Stabilizer(pipeline.Stabilizer):
    """Frame-by-frame stabilizer with a bounded lookahead.

    Examples
    --------
    >>> import cv2
import numpy as np
    >>> from steadyframe import Stabilizer
    >>> stab = Stabilizer(lookahead=2, radius=4)
    >>> rng = np.random.default_rng(0)
    >>> frames = [rng.integers(0, 255, (90, 120, 3), dtype=np.uint8) for _ in range(4)]
    >>> out = [f for fr in frames for f in stab.push(fr)] + stab.flush()
    >>> [f.index for f in out]
    [0, 1, 2, 3]
    """

    def __init__(self, *, preset: str = "default", config: Config | None = None, **options: Any):
        cfg = config if config is not None else build_config(preset, **options)
        super().__init__(cfg)


def make_stabilizer(preset: str = "default", **options: Any) -> Stabilizer:
    """A :class:`Stabilizer` built from a preset and flat options."""
    return Stabilizer(preset=preset, **options)
