"""The ``steadyframe`` command line: a thin layer over :mod:`steadyframe.api`.

Every failure prints one line, ``steadyframe: error: ...``, and exits with
status 2 (bad options), 1 (bad input, unwritable output, an internal error) or
128 + the signal number (SIGINT, SIGTERM, SIGHUP: temporary files are removed
first); see :func:`main`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import signal
import sys
import threading
from typing import Sequence

from .types import OptionError, SteadyframeError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"steadyframe: error: {message.splitlines()[0]}\n")


def _choices():
    """Registered channels, estimators, smoothers and the preset names."""
    from .config import PRESETS, option_choices

    return option_choices("channel"), option_choices("estimator"), option_choices("smoother"), list(PRESETS)


def _add_stabilize_options(p: argparse.ArgumentParser) -> None:
    from ._cli_options import add_pipeline_options

    groups = add_pipeline_options(p)
    o = groups.get("outputs") or p.add_argument_group("outputs")
    o.add_argument("--transforms", metavar="FILE", help="write the transforms log (.jsonl or .csv)")
    o.add_argument("--from-transforms", metavar="FILE", help="re-render from a transforms log, skipping analysis")
    o.add_argument("--panels", metavar="FILE", help="write a four-panel comparison video")
    o.add_argument("--plot", metavar="FILE", help="write the trajectory plot (PNG)")
    o.add_argument("--measure", action="store_true",
                   help="measure the motion left in the output video itself (about 1 ms a frame)")
    o.add_argument("--json", action="store_true", help="print the summary as one JSON document")
    o.add_argument("--quiet", "-q", action="store_true", help="no progress bar")



def _progress_bar(quiet: bool):
    if quiet or not sys.stderr.isatty() and not _force_progress():
        return None, lambda: None
    from tqdm import tqdm

    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total):
        bar = bars.get(stage)
        if bar is None:
            for b in bars.values():
                b.close()
            bar = bars[stage] = tqdm(total=total, desc=f"{stage:>8}", unit="frame", leave=False,
                                     file=sys.stderr, dynamic_ncols=True)
        bar.update(done - bar.n)

    def close():
        for b in bars.values():
            b.close()

    return progress, close


def _force_progress() -> bool:
    import os

    return os.environ.get("STEADYFRAME_PROGRESS") == "1"


def _print_summary(s: dict) -> None:
    """The run summary as a few aligned lines; a line whose values the summary
    lacks is left out (the summary is the API's; this only shows it)."""
    def has(*keys):
        return all(s.get(k) is not None for k in keys)

    lines = [f"stabilized {s.get('frames', '?')} frames -> {s.get('output', '?')} "
             f"({s.get('frames_out', '?')} written)"]
    if has("fps", "seconds"):
        channel = s.get("channel", "")
        mix = s.get("channels") or {}
        if len(mix) > 1:
            channel += " (" + ", ".join(f"{k} {v}" for k, v in mix.items()) + ")"
        lines.append(f"  speed        {s['fps']} fps ({s['seconds']} s), channel {channel}")
    if has("mean_keypoints", "mean_inliers"):
        lines.append(f"  features     {s['mean_keypoints']} keypoints, {s['mean_inliers']} inliers per frame (mean)")
    if has("fell_back"):
        counts = ", ".join(f"{k} {v}" for k, v in (s.get("status_counts") or {}).items())
        lines.append(f"  fallbacks    {s['fell_back']} frames ({counts})")
    if has("motion_intensity", "mean_displacement_px"):
        lines.append(f"  motion       {s['motion_intensity']} intensity, {s['mean_displacement_px']} px mean "
                     f"inter-frame shift")
    tail = f", mean correction {s['mean_correction_px']} px" if has("mean_correction_px") else ""
    if has("roughness_in_measured_px", "roughness_out_px"):
        lines.append(f"  shake        roughness {s['roughness_in_measured_px']} -> {s['roughness_out_px']} px/frame^2, "
                     f"high-frequency jitter {s.get('hf_jitter_in_px')} -> {s.get('hf_jitter_out_px')} px "
                     f"(measured on the videos){tail}")
    elif has("roughness_in_px", "path_roughness_out_px"):
        lines.append(f"  shake        roughness {s['roughness_in_px']} -> {s['path_roughness_out_px']} px/frame^2 "
                     f"(estimated from the camera path; --measure measures the output){tail}")
    if (s.get("max_zoom") or 1.0) > 1.0:
        lines.append(f"  zoom         {s.get('min_zoom', 1.0)}x to {s['max_zoom']}x (mean {s.get('mean_zoom', 1.0)}x), "
                     f"{s.get('cropped_pct_mean', 0)} % of the picture cropped on average")
    if "filled_pct_mean" in s:
        lines.append(f"  fill         {s['filled_pct_mean']} % of the frame filled from neighbouring frames on "
                     f"average, {s['filled_pct_max']} % at most ({s.get('replicated_pct_max', 0)} % replicated)")
    for kind, path in (s.get("outputs") or {}).items():
        if kind != "video":
            lines.append(f"  {kind:<12} {path}")
    if s.get("decode_errors"):
        lines.append(f"  warning      {len(s['decode_errors'])} decode problem(s): {s['decode_errors'][0]}")
    print("\n".join(lines))


def _cmd_stabilize(args) -> int:
    from .api import stabilize

    from ._cli_options import pipeline_options

    opts = pipeline_options(args)
    progress, close = _progress_bar(args.quiet or args.json)
    try:
        res = stabilize(args.input, args.output, preset=args.preset, transforms=args.transforms,
                        panels=args.panels, plot=args.plot, from_transforms=args.from_transforms,
                        progress=progress, measure=args.measure, **opts)
    finally:
        close()
    if args.json:
        print(json.dumps(res.summary, indent=2))
    else:
        _print_summary(res.summary)
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    progress, close = _progress_bar(args.quiet or args.json)
    try:
        result = run_demo(args.output, frames=args.frames, progress=progress)
    finally:
        close()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"steadyframe demo: a shaky clip synthesized from the photograph '{result['photo']}' "
          f"({result['width']}x{result['height']}, {result['frames']} frames, {result['jitter']} jitter, "
          f"{result['intensity']} intensity)")
    print(f"  residual jitter   {result['jitter_before_px']:.3f} px before -> "
          f"{result['jitter_after_px']:.3f} px after ({result['jitter_removed_pct']:.1f} % removed)")
    print(f"  speed             {result['fps']} fps end to end, channel {result['channel']}")
    print(f"  written to        {result['folder']}")
    for name, path in result["files"].items():
        print(f"    {name:<16} {path}")
    return 0


#: modules that add subcommands: each defines ``add_parsers(subparsers)`` and sets
#: ``func`` on its parsers; errors are SteadyframeError subclasses, as here.
_COMMAND_MODULES: tuple[str, ...] = ("._cli_measure", "._cli_live", "._cli_bench", "._cli_train", "._cli_batch")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="steadyframe", description="Video stabilization for shaky robot, drone and handheld footage.")
    parser.add_argument("--version", action="version", version=f"steadyframe {__version__}")
    parser.add_argument("--verbose", "-v", action="store_true", help="log diagnostics to stderr")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected internal error (also: STEADYFRAME_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("stabilize", help="stabilize a video file")
    p.add_argument("input", help="input video file or image folder")
    p.add_argument("output", help="output video (.mp4, .mov or .mkv)")
    _add_stabilize_options(p)
    p.set_defaults(func=_cmd_stabilize)

    d = sub.add_parser("demo", help="stabilize a built-in synthetic shaky clip with known ground truth")
    d.add_argument("--output", "-o", default="steadyframe-demo", help="folder to write into (default: %(default)s)")
    d.add_argument("--frames", type=int, default=240, help="clip length in frames (default: %(default)s)")
    d.add_argument("--json", action="store_true", help="print the result as one JSON document")
    d.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)

    # further command groups live in their own modules, each with add_parsers(sub)
    import importlib

    for mod in _COMMAND_MODULES:
        importlib.import_module(mod, __package__).add_parsers(sub)
    return parser


class _Signalled(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived: unwinds like Ctrl-C, so every
    ``with`` block and ``finally`` cleans up (temporary files are removed)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def _stop_signals_interrupt():
    """While inside, SIGINT/SIGTERM/SIGHUP raise :class:`_Signalled` in the main
    thread (outside it, or where signals cannot be set, nothing changes).
    Signals ignored at start (``nohup``, background jobs) stay ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    seen = []

    def handler(signum, frame):
        # a second signal while the first unwinds (Ctrl-C pressed twice) would
        # cut the clean-up short and leave temporary files: it is ignored; a
        # third stops at once
        seen.append(signum)
        if len(seen) != 2:
            raise _Signalled(signum)

    old = {}
    for sig in _STOP_SIGNALS:
        try:
            if signal.getsignal(sig) == signal.SIG_IGN:
                continue  # started under nohup, or as a background job: keep ignoring it
            old[sig] = signal.signal(sig, handler)
        except (OSError, ValueError):
            pass
    try:
        yield
    finally:
        for sig, h in old.items():
            try:
                signal.signal(sig, h)
            except (OSError, ValueError):
                pass


@contextlib.contextmanager
def _warnings_as_diagnostics():
    """Python warnings (numerical RuntimeWarnings ...) go to the log, which
    shows them with --verbose only; undone on the way out."""
    logging.captureWarnings(True)
    try:
        yield
    finally:
        logging.captureWarnings(False)


def _stdout_is_broken() -> bool:
    """Whether stdout is a pipe (or socket) whose reader has gone."""
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):
        return False
    try:
        import select

        p = select.poll()
        p.register(fd, select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in p.poll(0))
    except (OSError, ValueError, AttributeError):  # no poll() here: try a flush
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            return True
        except (OSError, ValueError):
            pass
        return False


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _debug_wanted(args) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get("STEADYFRAME_DEBUG", "") not in ("", "0")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Every failure ends with one line on stderr, ``steadyframe: error: ...``:
    status 2 for bad options, 1 for bad input or an unwritable output (and
    for an unexpected internal error, whose traceback ``--debug`` or
    ``STEADYFRAME_DEBUG=1`` shows), 128 + the signal number when SIGINT,
    SIGTERM or SIGHUP stopped the run (after removing its temporary files).
    A closed stdout (``steadyframe ... --json | head``) ends quietly with 141.
    """
    args = None
    with _stop_signals_interrupt(), _warnings_as_diagnostics():
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                                format="steadyframe: %(levelname)s: %(message)s")
            logging.getLogger("py.warnings").setLevel(logging.WARNING if args.verbose else logging.ERROR)
            return int(args.func(args) or 0)
        except OptionError as exc:
            _error(exc)
            return 2
        except SteadyframeError as exc:
            _error(exc)
            return 1
        except KeyboardInterrupt as exc:
            signum = exc.signum if isinstance(exc, _Signalled) else signal.SIGINT
            name = signal.Signals(signum).name if signum != signal.SIGINT else "Ctrl-C"
            _error(f"interrupted ({name}); unfinished outputs were not written")
            return 128 + int(signum)
        except BrokenPipeError:
            if _stdout_is_broken():
                _silence_stdout()
                return 141
            if _debug_wanted(args):
                raise
            _error("internal error: BrokenPipeError: a pipe closed early (--debug shows where)")
            return 1
        except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, not a traceback
            if _debug_wanted(args):
                raise
            detail = _one_line(exc)
            _error(f"internal error: {type(exc).__name__}{': ' + detail if detail else ''} "
                   f"(run with --debug or STEADYFRAME_DEBUG=1 for the traceback)")
            return 1


def _error(message: object) -> None:
    try:
        print(f"steadyframe: error: {_one_line(message)}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
