"""Shared helpers of the live tests: a simulated shaky camera and small HTTP utilities."""

from __future__ import annotations

import functools
import json
import urllib.error
import urllib.request

from steadyframe.bench.synth import SynthSpec, synthesize

FPS = 30.0


@functools.lru_cache(maxsize=4)
def shaky(n_frames: int = 160, size=(320, 180), seed: int = 5):
    """(clip, shaky frames, ideal frames) of a synthetic pan with high vibration, cached."""
    clip = synthesize(SynthSpec(size=size, n_frames=n_frames, fps=FPS, path="pan", jitter="vibration",
                                intensity="high", seed=seed))
    return clip, list(clip.shaky_frames()), list(clip.ideal_frames())


def get(url: str, timeout: float = 5.0, headers: dict | None = None):
    """(status, body bytes, headers) of a GET; HTTP errors are returned, not raised."""
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read(), r.headers
    except urllib.error.HTTPError as e:
        return e.code, e.read(), e.headers


def get_json(url: str, **kw):
    status, body, _ = get(url, **kw)
    return status, json.loads(body)


def post_json(url: str, doc: dict, timeout: float = 5.0, headers: dict | None = None):
    req = urllib.request.Request(url, data=json.dumps(doc).encode(), method="POST",
                                 headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def raw_http(port: int, data: bytes, timeout: float = 10.0):
    """Send raw bytes to 127.0.0.1:port and read one HTTP response: (status, headers dict, body).

    Raises AssertionError when the server closes the connection without a
    complete status line and headers (a dropped request), OSError on a reset.
    """
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as c:
        c.sendall(data)
        buf = b""
        while b"\r\n\r\n" not in buf:
            chunk = c.recv(65536)
            if not chunk:
                raise AssertionError(f"connection closed without an answer (got {buf[:80]!r})")
            buf += chunk
        head, body = buf.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        headers = {k.strip().lower(): v.strip() for k, v in (ln.split(":", 1) for ln in lines[1:] if ":" in ln)}
        n = int(headers.get("content-length", "0"))
        while len(body) < n:
            chunk = c.recv(65536)
            if not chunk:
                break
            body += chunk
        return status, headers, body[:n]
