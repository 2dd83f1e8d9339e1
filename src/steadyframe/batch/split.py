"""One long clip stabilized by several workers: segments analysed and rendered in parallel.

The clip is cut at keyframes into segments.  Each segment's motion is analysed
on a worker, starting at a keyframe a little before the segment (``overlap``
frames of warm-up, at least one), so the motion across every seam is measured
from the two real frames beside it.  The client joins the per-frame motions
into one trajectory and plans the path once over the whole clip
(:func:`steadyframe.engine.plan_clip`: the smoother and the crop or fill
planning see every frame, as in a single run).  The segments are then rendered
in parallel, each from its keyframe, with their source timestamps, and joined
by remuxing their packets, without re-encoding; the source's audio is copied
in when the container takes its codec.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..types import InputError, OptionError, OutputError

__all__ = ["PAIRWISE_CHANNELS", "ClipIndex", "index_clip", "split_points", "analyze_segment", "render_segment", "join_segments",
           "stabilize_split"]


@dataclass(frozen=True)
class ClipIndex:
    """Where a clip's frames are: every frame's pts in display order, the frame
    indices that are keyframes, and the stream's time base."""

    pts: tuple[int, ...]
    keyframes: tuple[int, ...]
    time_base: Fraction

    def keyframe_at_or_before(self, index: int) -> int:
        """The last keyframe index <= ``index`` (0 where there is none)."""
        best = 0
        for k in self.keyframes:
            if k > index:
                break
            best = k
        return best


def _open_video(src: str):
    import av

    try:
        c = av.open(os.fspath(src), mode="r", metadata_errors="ignore")
    except av.FFmpegError as e:
        raise InputError(f"{src}: not a video, or corrupt ({' '.join(str(e).split())})") from None
    vs = [v for v in c.streams.video if not (v.disposition & av.stream.Disposition.attached_pic)]
    if not vs:
        c.close()
        raise InputError(f"{src}: has no video stream")
    return c, vs[0]


def index_clip(src: str | os.PathLike) -> ClipIndex:
    """The :class:`ClipIndex` of the file ``src``, read from its packets (nothing is decoded).

    Raises InputError for a file whose video packets lack timestamps (it cannot
    be cut by time).
    """
    c, vs = _open_video(os.fspath(src))
    try:
        pts, keys = [], []
        for pkt in c.demux(vs):
            if pkt.size == 0:
                continue
            if pkt.pts is None:
                raise InputError(f"{src}: video packets without timestamps; it cannot be split")
            pts.append(int(pkt.pts))
            if pkt.is_keyframe:
                keys.append(int(pkt.pts))
        order = sorted(pts)
        rank = {p: i for i, p in enumerate(order)}
        if len(rank) != len(order):
            raise InputError(f"{src}: repeated video timestamps; it cannot be split")
        return ClipIndex(tuple(order), tuple(sorted(rank[k] for k in keys)) or (0,), Fraction(vs.time_base))
    finally:
        c.close()


def split_points(index: ClipIndex, segments: int) -> list[tuple[int, int]]:
    """Up to ``segments`` frame ranges ``[start, stop)`` covering the clip, each
    starting at a keyframe near an even share of the frames (fewer where the
    clip has fewer keyframes)."""
    n = len(index.pts)
    starts = {0}
    for k in range(1, max(1, segments)):
        starts.add(index.keyframe_at_or_before(round(k * n / segments)))
    s = sorted(starts)
    return [(a, b) for a, b in zip(s, s[1:] + [n]) if b > a]


def _frames(src: str, index: ClipIndex, start: int, stop: int) -> Iterator[Any]:
    """Frames ``start`` to ``stop - 1`` of ``src`` as :class:`steadyframe.io.Frame`, decoded
    from the keyframe at or before ``start`` (I420 planes where the picture allows, as a
    single run decodes them)."""
    from ..io import Frame

    c, vs = _open_video(src)
    try:
        vs.thread_type = "AUTO"
        rank = {p: i for i, p in enumerate(index.pts)}
        key = index.keyframe_at_or_before(start)
        if key > 0:
            c.seek(index.pts[key], stream=vs, backward=True, any_frame=False)
        tb = vs.time_base
        even = vs.codec_context.width % 2 == 0 and vs.codec_context.height % 2 == 0
        for pkt in c.demux(vs):
            for vf in pkt.decode():
                i = rank.get(vf.pts)
                if i is None or i < start:
                    continue
                if i >= stop:
                    return
                yuv = vf.to_ndarray() if even and vf.format.name == "yuv420p" else None
                image = None if yuv is not None else vf.to_ndarray(format="bgr24")
                yield Frame(image, i, vf.pts, float(vf.pts * tb), yuv)
    finally:
        c.close()


def analyze_segment(src: str, index: ClipIndex, start: int, stop: int, cfg, *, overlap: int = 8) -> list:
    """The frame reports of frames ``start`` to ``stop - 1`` (motion from each frame's
    predecessor), the analyzer warmed up on at least ``overlap`` frames before ``start``
    (from the keyframe at or before that); runs on a worker."""
    from ..analysis import MotionAnalyzer

    w, h = _size(src)
    first = index.keyframe_at_or_before(max(0, start - max(1, overlap))) if start > 0 else 0
    analyzer = MotionAnalyzer(cfg, w, h)
    out = []
    for fr in _frames(src, index, first, stop):
        rep = analyzer.analyze(fr.luma, fr.index, fr.time)
        if fr.index >= start:
            out.append(rep)
    return out


def _size(src: str) -> tuple[int, int]:
    from ..io import probe

    info = probe(src)
    if info.rotation:
        raise InputError(f"{src}: a rotated video is stabilized in one piece (it cannot be split)")
    return info.width, info.height


def render_segment(src: str, dst: str, index: ClipIndex, start: int, stop: int, corrections: np.ndarray,
                   cfg, *, fps: float, trajectory: np.ndarray | None = None, first: int | None = None) -> int:
    """Render frames ``start`` to ``stop - 1`` with their ``corrections`` into the video
    file ``dst`` (with their source timestamps); return the frames written.

    For a filling border, ``corrections`` and ``trajectory`` cover frames
    ``first`` to the segment's end plus its neighbours' window on both sides
    (see :func:`steadyframe.api.with_neighbours`); only the segment's own
    frames are written.
    """
    from ..io import VideoSink
    from ..render import Renderer, make_border

    w, h = _size(src)
    renderer = Renderer(make_border(cfg.render.border, (w, h)), interpolation=cfg.render.interpolation)
    first = start if first is None else first
    last = first + len(corrections)
    sink = VideoSink(dst, width=w, height=h, fps=fps, time_base=index.time_base, codec=cfg.render.codec,
                     crf=cfg.render.crf, preset=cfg.render.preset)
    n = 0
    try:
        items = ((fr, corrections[fr.index - first], None if trajectory is None else trajectory[fr.index - first])
                 for fr in _frames(src, index, first, last))
        if renderer.fills:
            from ..api import with_neighbours

            items = with_neighbours(items, renderer.policy.neighbours)
        for item in items:
            fr, correction = item[:2]
            if not start <= fr.index < stop:
                continue
            img, is_planes = renderer.render(fr, correction, planes=sink.takes_i420,
                                             neighbours=item[3] if len(item) > 3 else None)
            (sink.write_i420 if is_planes else sink.write)(img, pts=fr.pts)
            n += 1
    except BaseException:
        sink.abort()
        raise
    sink.close()
    return n


def join_segments(parts: list[str], dst: str, *, first_pts: list[int], time_base: Fraction,
                  audio_from: str | None = None) -> str | None:
    """Remux the video packets of the segment files ``parts`` (in order) into ``dst``,
    without re-encoding, each part shifted so its first frame keeps the source pts
    ``first_pts[i]`` (in ``time_base``); copy the first audio stream of ``audio_from``
    when the container takes its codec, up to the end of the last frame.  Returns
    ``"copy"`` or None (no audio)."""
    import av

    tmp = str(Path(dst).with_name(f".{Path(dst).name}.part{Path(dst).suffix}"))
    ins = [av.open(p, mode="r") for p in parts]
    audio_in = None
    try:
        tmpl = ins[0].streams.video[0]
        for c in ins[1:]:
            if bytes(c.streams.video[0].codec_context.extradata or b"") != bytes(tmpl.codec_context.extradata or b""):
                raise OutputError("the rendered segments differ in their codec parameters; they cannot be joined")
        out = av.open(tmp, mode="w")
        try:
            vo = out.add_stream_from_template(tmpl)
            ao = ai = None
            if audio_from is not None:
                audio_in = av.open(audio_from, mode="r", metadata_errors="ignore")
                if audio_in.streams.audio:
                    ai = audio_in.streams.audio[0]
                    if ai.codec_context.name in out.supported_codecs:
                        ao = out.add_stream_from_template(ai)
            end = None  # where the video ends (s): audio beyond it is dropped, as a single run drops it
            for c, p0 in zip(ins, first_pts):
                vs = c.streams.video[0]
                packets = [pk for pk in c.demux(vs) if pk.size]
                shift = int(round(p0 * time_base / vs.time_base)) - min(pk.pts for pk in packets)
                for pk in packets:
                    pk.pts += shift
                    pk.dts = pk.dts + shift if pk.dts is not None else None
                    stop = (pk.pts + (pk.duration or 0)) * vs.time_base
                    end = stop if end is None else max(end, stop)
                    pk.stream = vo
                    out.mux(pk)
            if ao is not None:
                for pk in audio_in.demux(ai):
                    if pk.size and not (end is not None and pk.pts is not None and pk.pts * ai.time_base >= end):
                        pk.stream = ao
                        out.mux(pk)
        finally:
            out.close()
        os.replace(tmp, dst)
        return "copy" if ao is not None else None
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    finally:
        for c in ins:
            c.close()
        if audio_in is not None:
            audio_in.close()


#: channels whose motion for a frame pair depends only on those two frames (they detect afresh in
#: every frame), so segments analysed apart give a single run's motions exactly
PAIRWISE_CHANNELS = frozenset({"orb", "sift", "akaze"})


def stabilize_split(src: str | os.PathLike, dst: str | os.PathLike, client, *, segments: int = 4,
                    overlap: int = 8, analysis: str = "auto", preset: str = "default", **options) -> dict:
    """Stabilize ``src`` into ``dst`` on the Dask ``client``'s workers, cut in up to
    ``segments`` pieces; return the run summary (as :func:`steadyframe.stabilize`'s,
    plus ``segments`` and ``analysis``) with the :class:`~steadyframe.engine.PathPlan`
    under ``"plan"``.

    ``analysis``: ``"parallel"`` analyses the segments on separate workers;
    ``"serial"`` analyses the whole clip in one task (rendering is parallel
    either way); ``"auto"`` is parallel for the channels of
    :data:`PAIRWISE_CHANNELS` and serial for the others.  Channels that carry
    state from frame to frame (the klt channel's tracks, the auto channel's
    choice) measure a segment's motions from where they started, so parallel
    analysis gives motions a little different from a single run's; serial
    analysis and the pairwise channels give a single run's corrections.  The
    path is planned once over the whole clip, as a single run plans it
    (offline, or with the lookahead of a one-pass setting).
    """
    from ..config import build_config
    from ..engine import check_config, one_pass_lookahead, plan_clip
    from ..io import probe
    from ..summary import summarize

    t0 = time.perf_counter()
    src, dst = os.fspath(src), os.fspath(dst)
    cfg = build_config(preset, **{k: v for k, v in options.items() if v is not None})
    check_config(cfg)
    info = probe(src)
    index = index_clip(src)
    ranges = split_points(index, segments)
    if analysis not in ("auto", "parallel", "serial"):
        raise OptionError(f"analysis must be auto, parallel or serial, got {analysis!r}")
    parallel = analysis == "parallel" or (analysis == "auto" and cfg.channel.name in PAIRWISE_CHANNELS)
    pieces = ranges if parallel else [(0, len(index.pts))]
    futs = [client.submit(analyze_segment, src, index, a, b, cfg, overlap=overlap, pure=False) for a, b in pieces]
    reports = [r for f in futs for r in f.result()]
    if len(reports) != len(index.pts):
        raise InputError(f"{src}: decoded {len(reports)} of its {len(index.pts)} frames; it cannot be split")
    size = (info.width, info.height)
    # planned as a single run plans it: offline, or following the path with the lookahead of a one-pass run
    lookahead = one_pass_lookahead(cfg)
    plan_cfg = cfg if lookahead is None else replace(cfg, smooth=replace(cfg.smooth, lookahead=lookahead))
    plan = plan_clip((r.motion for r in reports[1:]), size, plan_cfg)
    k = 0
    from ..render import make_border

    policy = make_border(cfg.render.border, size)
    if getattr(policy, "fills", False):
        k = int(policy.neighbours)
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    parts = [str(Path(dst).with_name(f".{Path(dst).stem}.seg{i:03d}{Path(dst).suffix}")) for i in range(len(ranges))]
    try:
        rfuts = []
        for part, (a, b) in zip(parts, ranges):
            lo, hi = max(0, a - k), min(len(reports), b + k)
            rfuts.append(client.submit(render_segment, src, part, index, a, b, plan.correction[lo:hi], cfg,
                                       fps=info.fps, trajectory=plan.trajectory[lo:hi], first=lo, pure=False))
        n_out = sum(f.result() for f in rfuts)
        audio = join_segments(parts, dst, first_pts=[index.pts[a] for a, _ in ranges], time_base=index.time_base,
                              audio_from=src if (info.has_audio and cfg.render.keep_audio) else None)
    finally:
        for p in parts:
            if os.path.exists(p):
                os.remove(p)
    summary = summarize(reports, plan, size, seconds=time.perf_counter() - t0, channel=cfg.channel.name)
    summary.update(frames_out=n_out, size=f"{size[0]}x{size[1]}", output=dst, segments=len(ranges), audio=audio,
                   analysis="parallel" if parallel else "serial")
    summary["plan"] = plan
    return summary
