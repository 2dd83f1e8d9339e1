"""``steadyframe live``: stabilize a camera, stream, file or folder in real time."""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

from .types import OptionError

__all__ = ["add_parsers"]


def add_parsers(sub) -> None:
    from .cli import _choices

    channels, _estimators, smoothers, presets = _choices()
    p = sub.add_parser("live", help="stabilize a live source in real time, optionally serving an operator page",
                       description="Stabilize a camera, RTSP/HTTP stream, video file (played at its own frame "
                                   "rate) or image folder in real time.")
    p.add_argument("--source", "-s", required=True, metavar="SRC",
                   help="camera index (0), device path (/dev/video0), rtsp:// or http:// URL, video file or image folder")
    p.add_argument("--latency-frames", type=int, default=3, metavar="N",
                   help="smoothing lookahead: output waits for N future frames (default: %(default)s)")
    p.add_argument("--preset", default="realtime", choices=presets, help="named settings (default: %(default)s)")
    p.add_argument("--channel", choices=channels, help="feature channel (default: klt)")
    p.add_argument("--smoother", choices=smoothers, help="path smoother (default: kalman)")
    p.add_argument("--strength", "--radius", dest="radius", type=int, metavar="FRAMES",
                   help="smoothing strength in frames (default: 10)")
    from .config import option_choices

    p.add_argument("--border", choices=option_choices("border"),
                   help="border policy; crop, adaptive, fit and fill work within the lookahead (default: replicate)")
    p.add_argument("--crop-ratio", type=float, metavar="R",
                   help="l1 smoother: keep this fraction of each side (default: 0.9 live)")
    p.add_argument("--max-zoom", type=float, metavar="Z", help="largest zoom a border policy may apply (default: 1.5)")
    p.add_argument("--zoom-cost", type=float, metavar="C",
                   help="fit border: what each percent of wider view is worth, as a share of the shake left, 0 to 1 "
                        "(default: 0.1)")
    p.add_argument("--loop", action="store_true", help="play a file or folder again when it ends")
    p.add_argument("--fps", type=float, help="frame rate of an image folder (default: 30)")
    p.add_argument("--record", metavar="OUT", help="save the stabilized stream (.mp4/.mkv/.mov h264, .avi mjpeg)")
    p.add_argument("--serve", nargs="?", const="", metavar="HOST:PORT",
                   help="serve the operator page (default address 127.0.0.1:8080)")
    tok = p.add_mutually_exclusive_group()
    tok.add_argument("--token", help="access token for the operator page (default: a random one, printed in the URL)")
    tok.add_argument("--no-token", action="store_true",
                     help="serve without an access token (loopback addresses only)")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a host name the page may be reached by, besides IP addresses, localhost and this "
                        "machine's name (repeatable)")
    p.add_argument("--queue", type=int, default=2, choices=[1, 2], help="frames allowed to wait (default: %(default)s)")
    p.add_argument("--open-timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for the source to open (default: %(default)s)")
    p.add_argument("--read-timeout", type=float, default=5.0, metavar="S",
                   help="seconds without a frame before a live source counts as stalled (default: %(default)s)")
    p.add_argument("--reconnect-tries", type=int, default=None, metavar="N",
                   help="give up after N failed reconnections in a row (default: never)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--json", action="store_true", help="print the final figures as one JSON document")
    p.add_argument("--quiet", "-q", action="store_true", help="no status line")
    p.set_defaults(func=_cmd_live)


def _quiet_libraries(args) -> None:
    """Keep OpenCV's and FFmpeg's own warnings off the terminal (one-line errors are ours)."""
    if getattr(args, "verbose", False):
        return
    try:
        import cv2

        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR - 1)
    except Exception:
        pass
    try:
        import av.logging

        av.logging.set_level(av.logging.FATAL)
    except Exception:
        pass


def _source(text: str):
    return int(text) if text.isdigit() else text


def _status_line(s: dict) -> str:
    lat = s.get("latency_ms_mean")
    return (f"{s['state']:<12} in {s['capture_fps']:5.1f} fps  out {s['fps_out']:5.1f} fps  "
            f"latency {lat if lat is not None else '-':>6} ms  inliers {s['inliers']:4d}  "
            f"{s['motion_intensity'] or '-':<6} {s['channel']:<5} strength {s['strength']:<3} "
            f"dropped {s['dropped']}  reconnects {s['reconnects']}")


def _cmd_live(args) -> int:
    from .live import LiveServer, LiveSession, parse_serve, is_loopback
    from .types import InputError

    _quiet_libraries(args)
    if args.latency_frames < 0:
        raise OptionError(f"--latency-frames must be >= 0, got {args.latency_frames}")
    if args.duration is not None and args.duration <= 0:
        raise OptionError("--duration must be > 0 seconds")
    if args.max_frames is not None and args.max_frames <= 0:
        raise OptionError("--max-frames must be > 0")
    host = port = None
    if args.serve is not None:
        host, port = parse_serve(args.serve)
        if not is_loopback(host) and args.no_token:
            raise OptionError(f"--no-token is only allowed on a loopback address, not {host}")
        if args.token is not None:
            from .live._security import check_token

            check_token(args.token)
    opts = {"channel": args.channel, "smoother": args.smoother, "radius": args.radius, "border": args.border,
            "crop_ratio": args.crop_ratio, "max_zoom": args.max_zoom, "zoom_cost": args.zoom_cost}
    session = LiveSession(
        _source(args.source), preset=args.preset, latency_frames=args.latency_frames, record=args.record,
        max_frames=args.max_frames, duration=args.duration,
        capture=dict(loop=args.loop, folder_fps=args.fps, queue_size=args.queue, open_timeout=args.open_timeout,
                     read_timeout=args.read_timeout, max_reconnects=args.reconnect_tries),
        **opts)
    server = None
    if host is not None:  # bind first: a busy port fails before the camera is opened
        token = None if args.no_token else (args.token if args.token is not None else True)
        server = LiveServer(session, host, port, token=token, allowed_hosts=args.allow_host)
    try:
        session.start()
    except InputError:
        if server is not None:
            server.close()
        raise
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
        session.stop()

    old = signal.signal(signal.SIGTERM, on_signal) if threading.current_thread() is threading.main_thread() else None
    show = not (args.quiet or args.json)
    tty = sys.stderr.isatty()
    try:
        if server is not None:
            server.start()
            print(f"steadyframe live: serving the operator page at {server.url}", file=sys.stderr, flush=True)
        last = 0.0
        while not session.wait(0.25):
            if show and tty and time.monotonic() - last >= 1.0:
                last = time.monotonic()
                print("\r" + _status_line(session.stats()), end="", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        session.stop()
    finally:
        session.close()
        if server is not None:
            server.close()
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        if show and tty:
            print(file=sys.stderr)
    s = session.stats()
    if args.json:
        print(json.dumps(s, indent=2))
    elif not args.quiet:
        print(f"live: {s['frames_processed']} frames from {s['source']} ({s['state']}), "
              f"{s['fps_out']} fps out, added latency {s['latency_ms_mean']} ms mean / {s['latency_ms_p95']} ms p95, "
              f"dropped {s['dropped']}, reconnects {s['reconnects']}, channel {s['channel']}")
        if args.record and s["frames_recorded"]:
            print(f"  recorded    {s['frames_recorded']} frames -> {args.record}")
    if session.error and s["state"] == "failed":
        raise InputError(session.error)
    if session.error and s["state"] != "failed":
        from .types import SteadyframeError

        raise SteadyframeError(session.error)
    return 0
