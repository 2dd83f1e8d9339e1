"""Who may talk to the operator server: session token, Host allowlist, Origin check.

Pure functions over header values, so each rule can be tested on its own
(``docs/live.md`` states the model they implement).
"""

from __future__ import annotations

import hmac
import ipaddress
import re
import secrets
import socket
from urllib.parse import urlsplit

from ..types import OptionError

__all__ = ["new_token", "check_token", "token_matches", "host_allowed", "origin_allowed", "cookie_name",
           "is_loopback", "host_only", "default_allowed_names"]

#: Characters a token may use: it travels in URLs, headers and a cookie unchanged.
_TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{1,256}")


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random session token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def check_token(token: str) -> str:
    """``token`` if it is usable (1-256 of ``A-Z a-z 0-9 . _ ~ -``), else OptionError."""
    if not isinstance(token, str) or not _TOKEN_RE.fullmatch(token):
        raise OptionError("--token must be 1 to 256 characters of A-Z a-z 0-9 . _ ~ - "
                          "(it travels in URLs and cookies unchanged)")
    return token


def token_matches(given: str | None, token: str) -> bool:
    """Constant-time comparison; False for a missing or non-ASCII value."""
    if not given:
        return False
    try:
        return hmac.compare_digest(given.encode("ascii"), token.encode("ascii"))
    except UnicodeEncodeError:
        return False


def cookie_name(port: int) -> str:
    """The cookie holding the token; per port, since cookies are shared across a host's ports."""
    return f"steadyframe_token_{port}"


def host_only(value: str) -> str | None:
    """The host part of a ``Host`` header value (``[::1]:8080`` -> ``::1``), lower-case; None if malformed."""
    v = value.strip().lower()
    if not v or any(c in v for c in "/\\@?#% \t"):
        return None
    if v.startswith("["):
        end = v.find("]")
        if end < 0 or (v[end + 1:] and not re.fullmatch(r":\d{1,5}", v[end + 1:])):
            return None
        return v[1:end]
    if v.count(":") == 1:
        v, port = v.split(":")
        if not re.fullmatch(r"\d{1,5}", port):
            return None
    elif ":" in v:
        return None
    return v.rstrip(".") or None


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False


def default_allowed_names(bound_host: str) -> set[str]:
    """Names accepted in ``Host`` besides IP literals: localhost, this machine's names, the bound name."""
    names = {"localhost"}
    for fn in (socket.gethostname, socket.getfqdn):
        try:
            n = fn().lower().rstrip(".")
        except OSError:
            continue
        if n:
            names.add(n)
    if bound_host and not _is_ip(bound_host.strip("[]")):
        names.add(bound_host.lower().rstrip("."))
    return names


def host_allowed(value: str | None, allowed_names: set[str]) -> bool:
    """Whether a request's ``Host`` header names this server.

    IP literals are always accepted (a page can only reach an IP-literal
    origin from that origin itself), names only when in ``allowed_names``:
    a DNS-rebinding page sends its own name and is refused.  A missing or
    malformed header is refused.
    """
    if not value:
        return False
    host = host_only(value)
    if host is None:
        return False
    return _is_ip(host) or host in allowed_names


def origin_allowed(origin: str | None, host: str | None, fetch_site: str | None) -> bool:
    """Whether a state-changing request comes from the operator page itself (or from no browser page).

    ``origin`` must be ``http(s)://`` + the request's own ``Host``.  Without an
    ``Origin`` header, a browser's ``Sec-Fetch-Site`` (if sent) must say
    ``same-origin`` or ``none``; a request with neither header is not from a
    web page (curl, scripts) and is allowed.  ``Origin: null`` is refused.
    """
    if origin is None:
        return fetch_site is None or fetch_site.strip().lower() in ("same-origin", "none")
    if not host:
        return False
    try:
        parts = urlsplit(origin.strip())
    except ValueError:
        return False
    if parts.scheme not in ("http", "https") or parts.path not in ("", "/") or parts.query or parts.fragment:
        return False
    return parts.netloc.lower() == host.strip().lower()
