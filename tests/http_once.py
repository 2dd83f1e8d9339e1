"""A loopback HTTP server that answers exactly one connection, for tests of sources read once."""

from __future__ import annotations

import socket
import threading


def serve_once(data: bytes, *, content_length: bool = True) -> tuple[int, threading.Thread, list]:
    """``(port, thread, served)``: serves ``data`` to the first connection on 127.0.0.1, then stops
    listening (a second connection is refused); ``served`` gets an item per connection answered."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    served: list = []

    def run():
        conn, _ = srv.accept()
        srv.close()
        served.append(1)
        with conn:
            req = b""
            while b"\r\n\r\n" not in req:
                chunk = conn.recv(4096)
                if not chunk:
                    return
                req += chunk
            head = b"HTTP/1.0 200 OK\r\nContent-Type: application/octet-stream\r\n"
            if content_length:
                head += b"Content-Length: %d\r\n" % len(data)
            try:
                conn.sendall(head + b"\r\n" + data)
            except OSError:
                pass

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return port, t, served
