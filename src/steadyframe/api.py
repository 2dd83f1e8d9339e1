"""Public entry points: :func:`stabilize` for files, :class:`Stabilizer` (from :mod:`steadyframe.engine`) for frames."""

from __future__ import annotations

import os
import time
from collections import deque
from contextlib import closing
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from ._threads import prefetch
from .analysis import MotionAnalyzer
from .config import Config, build_config
from .engine import (PathPlan, PathStep, Stabilizer, check_config, file_lookahead, one_pass_lookahead, plan_clip,
                     stream_lookahead)
from .io import VideoSink, atomic_path, check_outputs, open_source
from .render import Renderer, make_border
from .sinks import ThreadedVideo
from .summary import make_log, summarize
from .transforms_log import read_log, write_log
from .types import FrameReport, InputError, OptionError

__all__ = ["stabilize", "RunResult", "Stabilizer"]


def _no_progress(stage: str, done: int, total: int | None) -> None:
    return None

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
    plan : PathPlan
        Trajectory, smoothed path, corrections, zoom.
    outputs : dict
        Paths written, by kind (``video``, ``transforms``, ``panels``, ``plot``).
    config : Config
    """

    summary: dict
    reports: list[FrameReport]
    plan: PathPlan
    outputs: dict[str, str] = field(default_factory=dict)
    config: Config | None = None


def stabilize(src: str | os.PathLike, dst: str | os.PathLike, *, preset: str = "default",
              transforms: str | os.PathLike | None = None,
              panels: str | os.PathLike | None = None,
              plot: str | os.PathLike | None = None,
              from_transforms: str | os.PathLike | None = None,
              progress: Progress | None = None,
              measure: bool = False,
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
    measure : bool
        Measure the motion left in the output video itself (registering
        consecutive output frames, about a millisecond a frame) and report
        it as ``roughness_out_px`` / ``hf_jitter_out_px`` beside the input's;
        without it the summary has only ``path_roughness_out_px``, what the
        estimated path says is left.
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
    check_config(cfg)
    progress = progress or _no_progress
    check_outputs([src, from_transforms], {"video": dst, "transforms": transforms, "panels": panels, "plot": plot},
                  codec=cfg.render.codec)
    t0 = time.perf_counter()
    lookahead = None if from_transforms is not None else one_pass_lookahead(cfg)
    meters = _meters() if measure else None
    with open_source(src) as source:
        if lookahead is not None and source.rereadable:
            lookahead = file_lookahead(cfg)
        if lookahead is None and not source.rereadable:
            if from_transforms is not None:
                raise OptionError(f"{src} can be read only once: --from-transforms needs a file to read again")
            # a pipe, device or stream is read once: follow the path with a bounded lookahead instead
            lookahead = stream_lookahead(cfg)
        size = (source.width, source.height)
        info = {"source": str(src), "width": size[0], "height": size[1], "fps": source.fps,
                "frames": source.frame_count}
        meta = dict(total=source.frame_count, fps=source.fps, time_base=source.time_base,
                    audio=source.has_audio and cfg.render.keep_audio)
        if lookahead is not None:
            reports, plan, n_out = _run_one_pass(source, src, dst, panels, cfg, size, meta, progress, lookahead,
                                                 meters)
            decode_errors = list(source.decode_errors)
        else:
            if from_transforms is not None:
                reports = read_log(from_transforms).reports
                total = meta["total"]
                if total is not None and abs(len(reports) - total) > 1:
                    raise InputError(f"transforms log {from_transforms} has {len(reports)} frames but {src} has {total}")
            else:
                reports = _analyze(source.frames(planes=True), cfg, size, progress, meta["total"])
            decode_errors = list(source.decode_errors)
            if not reports:
                raise InputError(f"{src} has no video frames")
            plan = plan_clip((r.motion for r in reports[1:]), size, cfg)
            # (the reading thread stops before the source closes, whatever happens)
            with open_source(src) as again, closing(prefetch(again.frames(planes=True))) as decoded:
                last = len(plan.correction) - 1
                # a decoder that yields more frames on the second pass reuses the last correction
                pairs = ((fr, plan.correction[min(i, last)], plan.trajectory[min(i, last)])
                         for i, fr in enumerate(decoded))
                n_out = _render(again, dst, panels, pairs, cfg, size, meta, progress, meters=meters, warp_here=True)
    seconds = time.perf_counter() - t0
    summary = summarize(reports, plan, size, seconds=seconds, channel=cfg.channel.name)
    summary["passes"] = 1 if lookahead is not None else 2
    summary["frames_out"] = n_out
    summary["size"] = f"{size[0]}x{size[1]}"
    summary["output"] = str(dst)
    summary.update(meta.get("fill") or {})
    if meters is not None:
        summary["roughness_in_measured_px"] = round(meters[0].roughness, 3)
        summary["roughness_out_px"] = round(meters[1].roughness, 3)
        summary["hf_jitter_in_px"] = round(meters[0].hf_jitter, 3)
        summary["hf_jitter_out_px"] = round(meters[1].hf_jitter, 3)
    if decode_errors:
        summary["decode_errors"] = decode_errors
    outputs = {"video": str(dst)}
    if transforms is not None:
        header = dict(info, config=cfg.to_dict())
        write_log(transforms, make_log(reports, plan, header, summary))
        outputs["transforms"] = str(transforms)
    if panels is not None:
        outputs["panels"] = str(panels)
    if plot is not None:
        from .viz import plot_trajectory

        with atomic_path(plot, "plot") as tmp:
            plot_trajectory(plan.trajectory, plan.smoothed, size, tmp, fps=meta["fps"],
                            title=f"{Path(src).name}: raw vs smoothed ({cfg.smooth.method}, "
                                  f"radius {cfg.smooth.radius})")
        outputs["plot"] = str(plot)
    summary["outputs"] = outputs
    return RunResult(summary, reports, plan, outputs, cfg)


def _analyze(frames, cfg: Config, size, progress: Progress, total: int | None) -> list[FrameReport]:
    """First pass of a two-pass run: one report per frame (analysed from the luma plane when there is one).

    Two threads share the work: decoding and analysis-frame preparation, then
    features and fit (this thread).
    """
    analyzer = MotionAnalyzer(cfg, *size)
    reports: list[FrameReport] = []

    def prepared():
        for fr in frames:
            yield fr.time, analyzer.prepare(fr.luma)

    with closing(prefetch(prepared())) as ahead:
        for n, (t, gray) in enumerate(ahead):
            reports.append(analyzer.analyze(None, n, t, gray=gray))
            progress("analyze", n + 1, total)
    return reports


def _meters():
    """Measurers of the motion in the input and in the output video (``stabilize(measure=True)``)."""
    from .metrics import OutputMotion

    return OutputMotion(), OutputMotion()


def _luma(picture, is_planes: bool):
    h = picture.shape[0] * 2 // 3 if is_planes else picture.shape[0]
    return picture[:h] if is_planes else cv2.cvtColor(picture, cv2.COLOR_BGR2GRAY)


def _run_one_pass(source, src, dst, panels, cfg: Config, size, meta, progress, lookahead: int, meters=None):
    """Decode once: analyze, follow the path with a bounded lookahead and render in one stream.

    Three threads share the work: decoding and analysis-frame preparation, then
    features + fit + path (this thread), then warping and encoding.
    """
    stab = Stabilizer(replace(cfg, smooth=replace(cfg.smooth, lookahead=lookahead)), render=False)
    reports: list[FrameReport] = []
    steps: list[PathStep] = []

    def decoded():
        for fr in source.frames(planes=True):
            yield fr, stab.prepare(fr.luma)

    def corrected():
        def ready():
            with closing(prefetch(decoded())) as ahead:
                for fr, gray in ahead:
                    yield from stab.push(fr.luma, fr.time, gray=gray, payload=fr)
            yield from stab.flush()

        for out in ready():
            reports.append(out.report)
            steps.append(PathStep(out.index, out.trajectory, out.smoothed, out.correction, out.zoom))
            yield out.payload, out.correction, out.trajectory

    # (closing the chain stops the reading thread before the caller closes the source)
    with closing(corrected()) as chain:
        n_out = _render(source, dst, panels, chain, cfg, size, meta, progress, stage="stabilize", meters=meters)
    if not reports:
        raise InputError(f"{src} has no video frames")
    return reports, PathPlan.from_steps(steps), n_out


def with_neighbours(frames, k: int):
    """``(frame, correction, trajectory)`` in order -> the same with each frame's neighbours appended.

    The neighbours of frame ``t`` are up to ``k`` frames on each side, nearest
    first, as ``(image_j, W_t @ C_t @ inv(C_j))``: frame ``j`` warped into
    frame ``t``'s output by its known camera motion.  Holds ``2 k + 1`` frames.
    """
    window: deque = deque()
    pos = 0  # index in the window of the next frame to emit

    def emit(i):
        fr, W, C = window[i]
        M = W @ C
        near = sorted((j for j in range(len(window)) if j != i), key=lambda j: (abs(j - i), j > i))
        return fr, W, C, [(window[j][0].image, M @ np.linalg.inv(window[j][2])) for j in near]

    for item in frames:
        window.append(item)
        if len(window) - 1 - pos >= k:
            yield emit(pos)
            if pos >= k:
                window.popleft()
            else:
                pos += 1
    while pos < len(window):
        yield emit(pos)
        pos += 1


def _render(source, dst, panels, frames, cfg: Config, size, meta, progress: Progress, stage="render",
            meters=None, warp_here: bool = False) -> int:
    """Warp and encode ``(source_frame, correction, trajectory)`` triples; returns frames written.

    Warping runs in the writer thread, beside the encoder, or (``warp_here``,
    when this thread has nothing else to do) in this thread, so that warping
    the next frame overlaps encoding the last.  Both outputs are
    written atomically: on any exception neither replaces an existing file.
    A filling border policy composes each frame from its neighbours, so the
    frames go through a window of them first.
    """
    from .viz import four_panel

    w, h = size
    renderer = Renderer(make_border(cfg.render.border, size), interpolation=cfg.render.interpolation)
    sink_kw = dict(width=w, height=h, fps=meta["fps"], time_base=meta["time_base"], codec=cfg.render.codec,
                   crf=cfg.render.crf, preset=cfg.render.preset)
    audio_from = source if meta["audio"] else None
    sink = VideoSink(dst, audio_from=audio_from, **sink_kw)
    try:
        panel_sink = VideoSink(panels, **dict(sink_kw, codec="ffv1" if cfg.render.codec == "ffv1" else "h264")) \
            if panels else None
    except BaseException:
        sink.abort()
        raise

    if renderer.fills:
        frames = with_neighbours(frames, renderer.policy.neighbours)

    def compose(item):
        fr, correction = item[:2]
        img, is_planes = renderer.render(fr, correction, planes=sink.takes_i420,
                                         neighbours=item[3] if len(item) > 3 else None)
        return fr, img, is_planes

    def write(item):
        fr, img, is_planes = item if warp_here else compose(item)
        if meters is not None:
            meters[0].push(fr.luma)
            meters[1].push(_luma(img, is_planes))
        if is_planes:
            sink.write_i420(img, pts=fr.pts)
            img = cv2.cvtColor(img, cv2.COLOR_YUV2BGR_I420) if panel_sink is not None else None
        else:
            sink.write(img, pts=fr.pts)
        if panel_sink is not None:
            panel_sink.write(four_panel(fr.image, img), pts=fr.pts)

    with ThreadedVideo([sink, panel_sink], write) as out:
        for item in frames:
            out.submit(compose(item) if warp_here else item)
            progress(stage, out.submitted, meta["total"])
    meta["fill"] = renderer.fill_summary()
    return out.submitted
