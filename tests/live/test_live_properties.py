"""Property-based attacks on the operator server: settings bodies, headers, Host and Origin values.

The pure rules (settings parser, Host and Origin checks) are checked against
a plain statement of what they must accept; the HTTP handlers are driven over
loopback with generated requests, and every request must get an answer
(never a dropped connection or a 5xx) while the session keeps running.
"""

from __future__ import annotations

import itertools
import json
import math
import time

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from steadyframe.features import CHANNELS  # noqa: E402
from steadyframe.live import LiveServer, LiveSession, SimulatedCamera  # noqa: E402
from steadyframe.live._security import host_allowed, origin_allowed  # noqa: E402
from steadyframe.live._settings import MAX_BODY, BadRequest, parse_settings  # noqa: E402

from live_helpers import FPS, raw_http, shaky  # noqa: E402

NAMES = CHANNELS.names()
SAFE_CHANNELS = ["klt", "orb"]  # cheap to switch to, many times

json_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12))
json_values = st.recursive(json_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)), max_leaves=8)
strengths = st.one_of(st.integers(-300, 300), st.floats(allow_nan=True, allow_infinity=True),
                      st.sampled_from([0, 200, 201, -1, 12.0, 12.5, 1e400, -1e400, True, "12", None]))


def settings_docs(channels):
    return st.fixed_dictionaries({}, optional={
        "channel": st.one_of(st.sampled_from(channels + ["nope", "KLT", ""]), json_values),
        "strength": strengths,
        "zoom": json_values,
    })


def _expected(doc):
    """What a settings document must give: the accepted settings, or None for a 4xx."""
    if not isinstance(doc, dict) or set(doc) - {"channel", "strength"}:
        return None
    out = {}
    ch = doc.get("channel")
    if ch is not None:
        if not (isinstance(ch, str) and ch in NAMES):
            return None
        out["channel"] = ch
    v = doc.get("strength")
    if v is not None:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return None
        if not (math.isfinite(v) and float(v).is_integer() and 0 <= v <= 200):
            return None
        out["strength"] = int(v)
    return out or None


@settings(max_examples=300, deadline=None)
@given(doc=st.one_of(settings_docs(NAMES), json_values))
def test_settings_parser_accepts_exactly_the_valid_documents(doc):
    body = json.dumps(doc, allow_nan=True).encode()  # NaN / Infinity literals included on purpose
    want = _expected(doc) if len(body) <= MAX_BODY else None
    if "NaN" in body.decode() or "Infinity" in body.decode():
        want = None
    try:
        got = parse_settings(body, "application/json", NAMES)
    except BadRequest as exc:
        assert want is None, (doc, str(exc))
        assert 400 <= exc.status < 500 and str(exc)
        return
    assert got == want


@settings(max_examples=200, deadline=None)
@given(body=st.binary(max_size=300), ctype=st.sampled_from(
    ["application/json", "application/json; charset=utf-8", "text/plain", "", None,
     "application/x-www-form-urlencoded", "multipart/form-data"]))
def test_settings_parser_never_raises_anything_but_a_4xx(body, ctype):
    try:
        got = parse_settings(body, ctype, NAMES)
    except BadRequest as exc:
        assert 400 <= exc.status < 500
        return
    assert ctype is not None and ctype.startswith("application/json")
    assert set(got) <= {"channel", "strength"} and got


def test_settings_parser_fixed_attacks():
    for text, status in [(b'{"strength": 1e400}', 400), (b'{"strength": NaN}', 400), (b"[" * 4000, 400),
                         (b'{"strength": ' + b"9" * 4000 + b"}", 400), (b"\xff\xfe", 400), (b"", 400),
                         (b" " * (MAX_BODY + 1), 413), (b'{"channel": "klt"}' + b" " * MAX_BODY, 413)]:
        with pytest.raises(BadRequest) as e:
            parse_settings(text, "application/json", NAMES)
        assert e.value.status == status, text[:40]
    with pytest.raises(BadRequest) as e:
        parse_settings(b'{"strength": 5}', "text/plain", NAMES)  # what a cross-site form can send
    assert e.value.status == 415
    assert parse_settings(b'{"strength": 5.0, "channel": null}', "application/json", NAMES) == {"strength": 5}


hosts = st.one_of(st.text(max_size=30), st.sampled_from(
    ["127.0.0.1", "127.0.0.1:8080", "[::1]:8080", "localhost:1", "LOCALHOST", "evil.example", "evil.example:8080",
     "localhost.evil.example", "127.0.0.1.nip.io", "10.0.0.1", "[::1", "::1", "a@localhost", "localhost/x"]))


@settings(max_examples=300, deadline=None)
@given(host=hosts)
def test_host_allowlist_accepts_only_ip_literals_and_known_names(host):
    import ipaddress

    ok = host_allowed(host, {"localhost", "robot"})
    if not ok:
        return
    h = host.strip().lower()
    if h.startswith("["):
        h = h[1:h.index("]")]
    elif h.count(":") == 1:
        h = h.split(":")[0]
    h = h.rstrip(".")
    try:
        ipaddress.ip_address(h)
    except ValueError:
        assert h in ("localhost", "robot"), host


@settings(max_examples=300, deadline=None)
@given(origin=st.one_of(st.none(), st.text(max_size=40), st.sampled_from(
           ["http://127.0.0.1:8080", "https://127.0.0.1:8080", "http://evil.example", "null", "",
            "http://127.0.0.1:8080/", "http://127.0.0.1:8080.evil.example", "ftp://127.0.0.1:8080"])),
       fetch_site=st.one_of(st.none(), st.sampled_from(["same-origin", "same-site", "cross-site", "none", "x"])))
def test_origin_check_allows_only_the_page_itself(origin, fetch_site):
    ok = origin_allowed(origin, "127.0.0.1:8080", fetch_site)
    if origin is None:
        assert ok == (fetch_site in (None, "same-origin", "none"))
    else:
        assert ok == (origin.strip().lower().rstrip("/") in ("http://127.0.0.1:8080", "https://127.0.0.1:8080"))


# ---------------------------------------------------------------------- HTTP handlers over loopback

@pytest.fixture(scope="module")
def served():
    _, frames, _ = shaky(160)
    s = LiveSession(SimulatedCamera(lambda: itertools.cycle(frames), FPS), latency_frames=2).start()
    srv = LiveServer(s, "127.0.0.1", 0, token="t0ken", request_timeout=2.0, keepalive_timeout=2.0).start()
    yield s, srv
    srv.close()
    s.close()


def _post(port, body: bytes, ctype="application/json", extra=""):
    head = (f"POST /api/settings HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Steadyframe-Token: t0ken\r\n"
            f"Content-Type: {ctype}\r\nContent-Length: {len(body)}\r\nConnection: close\r\n{extra}\r\n")
    return raw_http(port, head.encode("latin-1") + body)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.one_of(settings_docs(SAFE_CHANNELS), json_values, st.binary(max_size=200)))
def test_every_settings_body_gets_an_answer_and_the_session_goes_on(served, doc):
    s, srv = served
    body = doc if isinstance(doc, bytes) else json.dumps(doc, allow_nan=True).encode()
    status, hdr, payload = _post(srv.port, body)
    answer = json.loads(payload)
    assert status in (200, 400, 413), (status, answer)
    if status == 200:
        assert answer["channel"] in SAFE_CHANNELS and 0 <= answer["strength"] <= 200
    else:
        assert answer["error"]
    assert s.running and s.error is None


header_names = st.text(alphabet=st.characters(min_codepoint=0x21, max_codepoint=0x7e, exclude_characters=":"),
                       min_size=1, max_size=20)
header_values = st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0xff), max_size=60)


_GUARDED = ("content-length", "transfer-encoding", "host", "origin", "sec-fetch-site", "x-steadyframe-token",
            "authorization", "cookie")


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(headers=st.lists(st.tuples(header_names, header_values), max_size=6),
       host=hosts, token=st.booleans(),
       cross=st.one_of(st.sampled_from(["null", "http://evil.example", "https://127.0.0.1.evil.example"]),
                       st.text(max_size=20).map(lambda t: "http://evil-" + t), st.just("sec-fetch-site")),
       length=st.one_of(st.none(), st.sampled_from(["abc", "-1", "1e3", "0x10", " ", "+5", "5, 5", "99999999999999"])),
       path=st.sampled_from(["/api/settings", "/api/stats", "/", "/nope", "/ws", "/stream/raw.mjpg?x=%ff"]))
def test_any_headers_get_an_answer_and_a_foreign_page_changes_nothing(served, headers, host, token, cross,
                                                                      length, path):
    """A request as a foreign page can shape it (any Host, any extra headers, a foreign Origin or
    Sec-Fetch-Site, even with the token) is answered 4xx and changes nothing."""
    s, srv = served
    before = s.stabilizer.stats()["strength"]
    body = b'{"strength": 199}'
    lines = [f"POST {path} HTTP/1.1", f"Host: {host}", "Content-Type: application/json", "Connection: close",
             f"Content-Length: {length if length is not None else len(body)}"]
    lines.append("Sec-Fetch-Site: cross-site" if cross == "sec-fetch-site" else f"Origin: {cross}")
    if token:
        lines.append("X-Steadyframe-Token: t0ken")
    lines += [f"{k}: {v}" for k, v in headers if k.lower() not in _GUARDED]
    data = ("\r\n".join(lines) + "\r\n\r\n").encode("utf-8", "surrogatepass") + body
    t0 = time.monotonic()
    status, hdr, payload = raw_http(srv.port, data, timeout=10)
    assert 400 <= status < 500, (status, payload[:200])
    assert time.monotonic() - t0 < 8
    assert s.stabilizer.stats()["strength"] == before != 199
    assert s.running and s.error is None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(headers=st.lists(st.tuples(header_names, header_values), max_size=8),
       method=st.sampled_from(["GET", "HEAD", "POST", "PUT", "OPTIONS", "BREW"]),
       path=st.sampled_from(["/", "/api/stats", "/api/channels", "/snapshot/raw.jpg", "/x", "/%00", "/..%2f"]))
def test_any_extra_headers_from_a_tool_get_an_answer(served, headers, method, path):
    """With the token and a good Host, whatever else a client sends is answered, never with a 5xx."""
    s, srv = served
    lines = [f"{method} {path} HTTP/1.1", f"Host: 127.0.0.1:{srv.port}", "X-Steadyframe-Token: t0ken",
             "Connection: close"]
    lines += [f"{k}: {v}" for k, v in headers if k.lower() not in _GUARDED]
    data = ("\r\n".join(lines) + "\r\n\r\n").encode("utf-8", "surrogatepass")
    status = raw_http(srv.port, data, timeout=10)[0]
    assert status < 500, status
    assert s.running and s.error is None


def test_malformed_framing_is_answered(served):
    s, srv = served
    port = srv.port
    base = f"Host: 127.0.0.1:{port}\r\nX-Steadyframe-Token: t0ken\r\nContent-Type: application/json\r\n"
    for cl in ("abc", "-1", "1.5", "", "18446744073709551617"):
        status = raw_http(port, f"POST /api/settings HTTP/1.1\r\n{base}Content-Length: {cl}\r\n\r\n".encode())[0]
        assert status == 400, cl
    # a body far over the limit is refused from its Content-Length, before it is read
    status = raw_http(port, f"POST /api/settings HTTP/1.1\r\n{base}Content-Length: 100000000\r\n\r\n".encode())[0]
    assert status == 413
    # chunked with more than the limit
    chunk = b"x" * (MAX_BODY + 10)
    data = (f"POST /api/settings HTTP/1.1\r\n{base}Transfer-Encoding: chunked\r\n\r\n".encode()
            + f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n0\r\n\r\n")
    assert raw_http(port, data)[0] == 413
    # a body shorter than announced: answered 408 once the read timeout has passed
    t0 = time.monotonic()
    status = raw_http(port, f"POST /api/settings HTTP/1.1\r\n{base}Content-Length: 50\r\n\r\n{{".encode())[0]
    assert status == 408 and time.monotonic() - t0 < srv.request_timeout + 5
    # a form post (what a cross-site HTML form can send) and a wrong method
    assert _post(port, b"strength=5", ctype="application/x-www-form-urlencoded")[0] == 415
    assert raw_http(port, f"DELETE /api/settings HTTP/1.1\r\n{base}\r\n".encode())[0] == 405
    assert raw_http(port, f"GET /api/settings HTTP/1.1\r\n{base}\r\n".encode())[0] == 405
    assert s.running and s.error is None
