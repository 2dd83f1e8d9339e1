"""Synthetic clips for the steadyframe.io tests (made with PyAV directly).

No ``__init__.py`` in tests/io on purpose: a package named ``io`` would shadow
the standard library module.  Test modules import this file by name.
"""

from __future__ import annotations

from fractions import Fraction

import av
import numpy as np


def pattern_frames(n: int, width: int = 96, height: int = 64, seed: int = 0) -> list[np.ndarray]:
    """Smooth moving colour pattern (compresses well, unique per frame)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    phase = rng.uniform(0, 2 * np.pi, 3)
    out = []
    for i in range(n):
        chans = [
            127 + 100 * np.sin(xx / 9.0 + i * 0.3 + phase[0]),
            127 + 100 * np.cos(yy / 7.0 - i * 0.2 + phase[1]),
            127 + 100 * np.sin((xx + yy) / 13.0 + i * 0.1 + phase[2]),
        ]
        img = np.stack(chans, axis=-1).astype(np.uint8)
        img[:8, :8] = (i * 7) % 256  # a frame-number patch
        out.append(np.ascontiguousarray(img))
    return out


def asymmetric_image(width: int = 96, height: int = 64) -> np.ndarray:
    """An image whose rotations are all different: bright block top-left."""
    img = np.full((height, width, 3), 40, np.uint8)
    img[: height // 3, : width // 4] = (250, 250, 250)
    img[-height // 4:, -width // 6:] = (0, 0, 200)
    return img


def make_clip(path, frames, *, fps=30, codec="libx264", pix_fmt="yuv420p", rotation=None,
              pts=None, time_base=None, audio_seconds=None, audio_codec="aac", audio_rate=48000,
              options=None):
    """Write ``frames`` (BGR) with PyAV; optional display rotation, pts, sine audio."""
    out = av.open(str(path), "w")
    rate = Fraction(fps).limit_denominator(1001)
    vs = out.add_stream(codec, rate=rate, options=options or {})
    h, w = frames[0].shape[:2]
    vs.width, vs.height, vs.pix_fmt = w, h, pix_fmt
    tb = time_base or 1 / rate
    vs.codec_context.time_base = tb
    vs.time_base = tb
    if rotation is not None:
        vs.set_display_rotation(rotation)
    aus = None
    if audio_seconds:
        aus = out.add_stream(audio_codec, rate=audio_rate, layout="mono")
    for i, img in enumerate(frames):
        f = av.VideoFrame.from_ndarray(img, format="bgr24")
        f.pts = pts[i] if pts is not None else i
        f.time_base = tb
        for p in vs.encode(f):
            out.mux(p)
    for p in vs.encode(None):
        out.mux(p)
    if aus is not None:
        n_total = int(audio_seconds * audio_rate)
        fmt = "fltp" if audio_codec == "aac" else "s16"
        chunk = 1024
        for start in range(0, n_total, chunk):
            n = min(chunk, n_total - start)
            t = (np.arange(start, start + n) / audio_rate).astype(np.float32)
            x = 0.3 * np.sin(2 * np.pi * 440 * t)
            arr = x[None, :].astype(np.float32) if fmt == "fltp" else (x * 32767).astype(np.int16)[None, :]
            af = av.AudioFrame.from_ndarray(arr, format=fmt, layout="mono")
            af.sample_rate = audio_rate
            af.pts = start
            af.time_base = Fraction(1, audio_rate)
            for p in aus.encode(af):
                out.mux(p)
        for p in aus.encode(None):
            out.mux(p)
    out.close()
    return path


def make_audio_only(path, seconds=0.5, rate=16000):
    out = av.open(str(path), "w")
    st = out.add_stream("pcm_s16le", rate=rate, layout="mono")
    x = (np.sin(np.arange(int(seconds * rate)) / 5.0) * 10000).astype(np.int16)[None, :]
    af = av.AudioFrame.from_ndarray(x, format="s16", layout="mono")
    af.sample_rate = rate
    af.pts = 0
    for p in st.encode(af):
        out.mux(p)
    for p in st.encode(None):
        out.mux(p)
    out.close()
    return path


def audio_duration(path) -> float:
    """Seconds of decoded audio in ``path`` (0.0 when it has none)."""
    with av.open(str(path)) as c:
        if not c.streams.audio:
            return 0.0
        st = c.streams.audio[0]
        n = 0
        rate = st.codec_context.sample_rate
        for f in c.decode(st):
            n += f.samples
        return n / rate


def video_pts(path) -> tuple[list[int], Fraction]:
    with av.open(str(path)) as c:
        st = c.streams.video[0]
        return [f.pts for f in c.decode(st)], Fraction(st.time_base)
