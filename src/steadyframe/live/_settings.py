"""Validation of a settings change sent to the operator server (``POST /api/settings``)."""

from __future__ import annotations

import json
import math

from ..types import SteadyframeError

__all__ = ["BadRequest", "parse_settings", "json_safe", "MAX_BODY", "STRENGTH_RANGE"]

#: Largest request body accepted, in bytes.
MAX_BODY = 4096
#: Smoothing strengths accepted, in frames (inclusive).
STRENGTH_RANGE = (0, 200)


class BadRequest(SteadyframeError):
    """A request the server answers with ``status`` (4xx) and this message."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def json_safe(doc):
    """``doc`` with non-finite floats replaced by None (JSON has no NaN or infinity)."""
    if isinstance(doc, float):
        return doc if math.isfinite(doc) else None
    if isinstance(doc, dict):
        return {k: json_safe(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [json_safe(v) for v in doc]
    return doc


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number")


def parse_settings(body: bytes, content_type: str | None, channels) -> dict:
    """``{"channel": str, "strength": int}`` (either or both) from a JSON request body.

    ``channels`` is the collection of valid channel names.  Raises
    :class:`BadRequest` with status 415 when the body is not declared
    ``application/json``, 413 when it exceeds :data:`MAX_BODY`, and 400 for
    anything else that is not one JSON object with known keys and valid,
    finite values.  Never raises anything else.
    """
    ctype = (content_type or "").split(";")[0].strip().lower()
    if ctype != "application/json":
        raise BadRequest(415, "settings must be sent as application/json")
    if len(body) > MAX_BODY:
        raise BadRequest(413, f"request body over {MAX_BODY} bytes")
    try:
        text = body.decode("utf-8")
        doc = json.loads(text, parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise BadRequest(400, f"bad request body: {str(exc).splitlines()[0][:200] if str(exc) else 'not JSON'}") from None
    if not isinstance(doc, dict):
        raise BadRequest(400, "expected a JSON object such as {\"channel\": \"orb\", \"strength\": 12}")
    unknown = sorted(str(k)[:40] for k in doc if k not in ("channel", "strength"))
    if unknown:
        raise BadRequest(400, f"unknown setting(s): {', '.join(unknown)}")
    out: dict = {}
    if doc.get("channel") is not None:
        ch = doc["channel"]
        if not isinstance(ch, str) or ch not in channels:
            shown = repr(ch)[:60] if isinstance(ch, (str, int, float, bool)) else type(ch).__name__
            raise BadRequest(400, f"unknown channel {shown}; choose one of: {', '.join(sorted(channels))}")
        out["channel"] = ch
    if doc.get("strength") is not None:
        v = doc["strength"]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise BadRequest(400, "strength must be a whole number of frames")
        if isinstance(v, float) and not (math.isfinite(v) and v.is_integer()):
            raise BadRequest(400, "strength must be a finite whole number of frames")
        lo, hi = STRENGTH_RANGE
        if not lo <= v <= hi:
            raise BadRequest(400, f"strength must be {lo}..{hi} frames")
        out["strength"] = int(v)
    if not out:
        raise BadRequest(400, "give channel and/or strength")
    return out
