"""A corpus of bad inputs and absurd options against ``steadyframe stabilize`` and
``steadyframe evaluate``, generated in a temporary folder.

Every case asserts: a failure exits non-zero with exactly one line on stderr,
``steadyframe: error: ...`` (not an internal error, no traceback); an output
that existed before a failed run is left byte for byte; no temporary file is
left next to the outputs; the inputs are never touched.  Cases that should
work (a truncated Matroska file, an odd frame size, an image folder, a named
pipe ...) must exit 0 and write their outputs.

The commands run in-process through ``steadyframe.cli.main`` (fast); the
signal and broken-pipe cases run in a child process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import av
import cv2
import numpy as np
import pytest

from http_once import serve_once
from steadyframe.cli import main
from steadyframe.io import read_frames, write_frames

W, H, N = 64, 48, 10
PRECIOUS = b"precious bytes that a failed run must not touch\n"


# ------------------------------------------------------------------- the corpus


def _encode(path: Path, frames, *, codec="libx264", pix_fmt="yuv420p", options=None):
    with av.open(str(path), "w", options=options or {}) as out:
        s = out.add_stream(codec, rate=30)
        s.height, s.width = frames[0].shape[:2]
        s.pix_fmt = pix_fmt
        for i, img in enumerate(frames):
            f = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="bgr24")
            f.pts = i
            for p in s.encode(f):
                out.mux(p)
        for p in s.encode(None):
            out.mux(p)
    return path


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict[str, Path]:
    """Every input of the corpus, by name (64x48 pixels, 10 frames)."""
    from steadyframe.bench.synth import SynthSpec, synthesize, write_clip

    d = tmp_path_factory.mktemp("corpus")
    clip = synthesize(SynthSpec(size=(W, H), n_frames=N, path="pan", jitter="vibration", intensity="high", seed=5))
    good = Path(write_clip(clip, d / "synth", codec="h264")["shaky"])
    frames = read_frames(good)
    c: dict[str, Path] = {"good": good}
    write_frames(d / "good.mkv", frames, 30, codec="ffv1")
    c["good_mkv"] = d / "good.mkv"
    data = (d / "good.mkv").read_bytes()
    (d / "truncated.mkv").write_bytes(data[: len(data) * 6 // 10])
    c["truncated_mkv"] = d / "truncated.mkv"
    mp4 = good.read_bytes()
    (d / "truncated.mp4").write_bytes(mp4[: len(mp4) // 2])  # index (moov) at the end: gone
    c["truncated_mp4"] = d / "truncated.mp4"
    fs = _encode(d / "faststart.mp4", frames, options={"movflags": "faststart"}).read_bytes()
    (d / "truncated_faststart.mp4").write_bytes(fs[: len(fs) * 8 // 10])
    c["truncated_faststart"] = d / "truncated_faststart.mp4"
    bad = bytearray(data)
    rng = np.random.default_rng(7)
    lo, hi = len(bad) // 3, 2 * len(bad) // 3
    bad[lo:hi] = rng.integers(0, 256, hi - lo, dtype=np.uint8).tobytes()
    (d / "corrupt.mkv").write_bytes(bytes(bad))
    c["corrupt_mkv"] = d / "corrupt.mkv"
    head = bytearray(data)
    head[600:] = bytes(len(head) - 600)  # header kept, every payload zeroed
    (d / "payload_zeroed.mkv").write_bytes(bytes(head))
    c["payload_zeroed"] = d / "payload_zeroed.mkv"
    with av.open(str(d / "zero_frames.mp4"), "w") as out:
        s = out.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
    c["zero_frames"] = d / "zero_frames.mp4"
    c["one_frame"] = _encode(d / "one_frame.mp4", frames[:1])
    write_frames(d / "odd.mkv", [f[:H - 1, :W - 1] for f in frames], 30, codec="ffv1")
    c["odd_size"] = d / "odd.mkv"
    c["tiny_size"] = _encode(d / "tiny.mkv", [cv2.resize(f, (8, 6)) for f in frames], codec="ffv1", pix_fmt="bgr0")
    with av.open(str(d / "audio_only.wav"), "w") as out:
        st = out.add_stream("pcm_s16le", rate=8000, layout="mono")
        af = av.AudioFrame.from_ndarray(np.zeros((1, 4000), np.int16), format="s16", layout="mono")
        af.sample_rate, af.pts = 8000, 0
        for p in list(st.encode(af)) + list(st.encode(None)):
            out.mux(p)
    c["audio_only"] = d / "audio_only.wav"
    imgs = d / "images"
    imgs.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(imgs / f"f{i}.png"), f)
    (imgs / "notes.txt").write_text("not an image")
    c["image_folder"] = imgs
    mixed = d / "mixed_images"
    mixed.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(mixed / f"f{i}.png"), f if i != 4 else cv2.resize(f, (W // 2, H // 2)))
    (mixed / "f5.png").write_bytes(b"not a png at all")
    c["mixed_images"] = mixed
    (d / "no_images").mkdir()
    (d / "no_images" / "readme.txt").write_text("nothing to see")
    c["no_images"] = d / "no_images"
    (d / "notes.mp4").write_text("this is a text file, not a video\n" * 40)
    c["text_as_mp4"] = d / "notes.mp4"
    (d / "empty.mp4").write_bytes(b"")
    c["empty"] = d / "empty.mp4"
    (d / "random.mkv").write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    c["random_bytes"] = d / "random.mkv"
    c["missing"] = d / "no_such_file.mp4"
    (d / "log.jsonl").write_text('{"format": "steadyframe-transforms", "version": 1}\n{"index": 0, "motion": [1]}\n')
    c["bad_log"] = d / "log.jsonl"
    eye = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    rows = [{"index": i, "motion": eye if i != 1 else [1, 2, 0, 2, 4, 0, 0, 0, 1], "trajectory": eye,
             "smoothed": eye, "correction": eye} for i in range(N)]
    (d / "singular.jsonl").write_text("\n".join(json.dumps(r) for r in
                                                [{"format": "steadyframe-transforms", "version": 1}] + rows))
    c["singular_log"] = d / "singular.jsonl"
    big = synthesize(SynthSpec(size=(W + 16, H + 12), n_frames=N, seed=6))
    c["other_size"] = Path(write_clip(big, d / "other", codec="h264")["shaky"])
    return c


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(folder.rglob("*")) if not p.is_fifo()}


@dataclass
class Run:
    rc: int
    stderr: str
    stdout: str
    lines: list[str] = field(default_factory=list)


def _run_main(argv, capfd) -> Run:
    capfd.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else 1
    out, err = capfd.readouterr()
    return Run(rc, err, out, [ln for ln in err.splitlines() if ln.strip()])


def _assert_clean_failure(r: Run) -> str:
    assert r.rc != 0, f"expected a failure, got exit 0: {r.stdout[-300:]}"
    assert "Traceback" not in r.stderr, r.stderr
    assert len(r.lines) == 1, f"expected one line on stderr, got {len(r.lines)}:\n{r.stderr}"
    line = r.lines[0]
    assert line.startswith("steadyframe: error: "), line
    assert "internal error" not in line, line
    return line


def _assert_no_leftovers(out: Path, before: dict[str, bytes], written: set[str]) -> None:
    after = _snapshot(out)
    for name, data in before.items():
        if name not in written:
            assert after.get(name) == data, f"{name} was changed or removed"
    extra = set(after) - set(before) - written
    assert not extra, f"left behind: {sorted(extra)}"


# A case: argv built from (corpus, output folder); expected outcome "error" (with
# words the message must contain), "ok" (with the outputs it must write) or
# "either" (damaged input that may or may not yield frames: clean either way).
@dataclass
class Case:
    argv: Callable[[dict, Path], list]
    expect: str
    words: tuple[str, ...] = ()
    writes: tuple[str, ...] = ("o.mp4",)
    precreate: tuple[str, ...] = ("o.mp4",)


def S(src_key, *extra, out="o.mp4"):
    return lambda c, o: ["stabilize", c[src_key], o / out, "-q", *[_sub(x, c, o) for x in extra]]


def E(src_key, *extra):
    return lambda c, o: ["evaluate", c[src_key], "-q", *[_sub(x, c, o) for x in extra]]


def _sub(x, c, o):
    """``{out}/name`` -> a path in the output folder; ``{in:key}`` -> a corpus path."""
    if isinstance(x, str) and x.startswith("{out}/"):
        return o / x[len("{out}/"):]
    if isinstance(x, str) and x.startswith("{in:"):
        return c[x[4:-1]]
    return x


STABILIZE = {
    # inputs that cannot work
    "missing": Case(S("missing"), "error", ("no_such_file.mp4",)),
    "text_as_mp4": Case(S("text_as_mp4"), "error", ("notes.mp4",)),
    "empty_file": Case(S("empty"), "error", ("empty",)),
    "random_bytes": Case(S("random_bytes"), "error", ("random.mkv",)),
    "truncated_mp4_no_index": Case(S("truncated_mp4"), "error", ("truncated.mp4",)),
    "zero_frames": Case(S("zero_frames"), "error", ("frame",)),
    "payload_zeroed": Case(S("payload_zeroed"), "error", ("payload_zeroed.mkv",)),
    "audio_only": Case(S("audio_only"), "error", ("no video stream",)),
    "folder_without_images": Case(S("no_images"), "error", ("no image files",)),
    "no_such_camera": Case(lambda c, o: ["stabilize", "97", o / "o.mp4", "-q"], "error", ("camera 97",)),
    "url_refused": Case(lambda c, o: ["stabilize", "http://127.0.0.1:9/clip.mp4", o / "o.mp4", "-q"], "error",
                        ("127.0.0.1:9",)),
    "device": Case(lambda c, o: ["stabilize", "/dev/null", o / "o.mp4", "-q"], "error", ("/dev/null",)),
    "bad_transforms_log": Case(S("good", "--from-transforms", "{in:bad_log}"), "error", ("line 2",)),
    "singular_motion_in_log": Case(S("good", "--from-transforms", "{in:singular_log}"), "error", ("line 3",)),
    "missing_transforms_log": Case(S("good", "--from-transforms", "{out}/none.jsonl"), "error", ("none.jsonl",)),
    "log_of_another_clip": Case(lambda c, o: ["stabilize", c["one_frame"], o / "o.mp4", "-q",
                                              "--from-transforms", o / "t.jsonl"], "error", ("frames",),
                                precreate=("o.mp4",)),
    # damaged inputs that still have frames, and unusual but valid ones
    "truncated_mkv": Case(S("truncated_mkv", "--json"), "ok"),
    "truncated_faststart_mp4": Case(S("truncated_faststart", "--json"), "ok"),
    "corrupt_middle": Case(S("corrupt_mkv"), "either"),
    "one_frame": Case(S("one_frame"), "either"),
    "odd_size": Case(S("odd_size"), "ok"),
    "tiny_size": Case(S("tiny_size"), "either"),
    "image_folder": Case(S("image_folder"), "ok"),
    "image_folder_with_bad_files": Case(S("mixed_images"), "ok"),
    "all_outputs": Case(S("good", "--transforms", "{out}/t.csv", "--panels", "{out}/p.mp4",
                          "--plot", "{out}/plot.png"), "ok", writes=("o.mp4", "t.csv", "p.mp4", "plot.png"),
                        precreate=("o.mp4", "t.csv")),
    # absurd options
    "radius_negative": Case(S("good", "--radius", "-1"), "error", ("radius",)),
    "max_zoom_100": Case(S("good", "--max-zoom", "100"), "error", ("zoom",)),
    "crf_99": Case(S("good", "--crf", "99"), "error", ("crf",)),
    "analysis_width_3": Case(S("good", "--analysis-width", "3"), "error", ("width",)),
    "scale_negative": Case(S("good", "--scale", "-0.5"), "error", ("scale",)),
    "scale_7": Case(S("good", "--scale", "7"), "error", ("scale",)),
    "lookahead_negative": Case(S("good", "--lookahead", "-5"), "error", ("lookahead",)),
    "threshold_negative": Case(S("good", "--threshold", "-1"), "error", ("threshold",)),
    "ratio_5": Case(S("good", "--ratio", "5"), "error", ("ratio",)),
    "unknown_channel": Case(S("good", "--channel", "nope"), "error", ("channel",)),
    "radius_not_a_number": Case(S("good", "--radius", "lots"), "error", ("radius",)),
    # outputs that cannot be written
    "output_is_input": Case(lambda c, o: ["stabilize", o / "o.mp4", o / "o.mp4", "-q"], "error", ("input",)),
    "output_extension": Case(S("good", out="o.xyz"), "error", (".xyz",), precreate=("o.xyz",)),
    "codec_extension": Case(S("good", "--codec", "ffv1"), "error", ("ffv1",)),
    "output_folder_missing": Case(S("good", out="no/such/o.mp4"), "error", ("does not exist",), precreate=()),
    "output_is_a_device": Case(lambda c, o: ["stabilize", c["good"], "/dev/null", "-q"], "error",
                               ("not a regular file",), precreate=()),
    "output_is_directory": Case(S("good", out="adir"), "error", ("directory",), precreate=()),
    "plot_extension": Case(S("good", "--plot", "{out}/plot.xyz"), "error", ("plot.xyz",)),
    "transforms_extension": Case(S("good", "--transforms", "{out}/t.txt"), "error", ("t.txt",),
                                 precreate=("o.mp4", "t.txt")),
    "panels_same_as_output": Case(S("good", "--panels", "{out}/o.mp4"), "error", ("o.mp4",)),
    "plot_same_as_transforms": Case(S("good", "--plot", "{out}/x.png", "--transforms", "{out}/x.png"), "error",
                                    ("x.png",), precreate=("o.mp4", "x.png")),
    "transforms_onto_input": Case(lambda c, o: ["stabilize", c["good"], o / "o.mp4", "-q", "--transforms",
                                                c["good"]], "error", ("shaky.mp4",)),
    "panels_in_missing_folder": Case(S("good", "--panels", "{out}/none/p.mp4"), "error", ("does not exist",)),
}

#: Cases that fail today because of code outside this suite's reach (see the reasons).
KNOWN: dict[str, str] = {}

EVALUATE = {
    "missing": Case(E("missing"), "error", ("no_such_file.mp4",), writes=(), precreate=()),
    "text_as_mp4": Case(E("text_as_mp4"), "error", ("notes.mp4",), writes=(), precreate=()),
    "audio_only": Case(E("audio_only"), "error", ("no video stream",), writes=(), precreate=()),
    "zero_frames": Case(E("zero_frames"), "error", ("frame",), writes=(), precreate=()),
    "one_frame": Case(E("one_frame"), "error", (), writes=(), precreate=()),
    "truncated_mkv": Case(E("truncated_mkv", "--json"), "ok", writes=(), precreate=()),
    "corrupt_middle": Case(E("corrupt_mkv"), "either", writes=(), precreate=()),
    "image_folder": Case(E("image_folder"), "ok", writes=(), precreate=()),
    "folder_without_images": Case(E("no_images"), "error", ("no image files",), writes=(), precreate=()),
    "reference_other_size": Case(E("good", "--reference", "{in:other_size}"), "error", (), writes=(),
                                 precreate=()),
    "reference_missing": Case(E("good", "--reference", "{in:missing}"), "error", ("no_such_file",), writes=(),
                              precreate=()),
    "ideal_is_text": Case(E("good", "--ideal", "{in:text_as_mp4}"), "error", ("notes.mp4",), writes=(),
                          precreate=()),
    "max_frames_zero": Case(E("good", "--max-frames", "0"), "error", ("max-frames",), writes=(), precreate=()),
    "max_frames_negative": Case(E("good", "--max-frames", "-3"), "error", ("max-frames",), writes=(),
                                precreate=()),
    "report_is_a_file": Case(E("good", "--report", "{out}/o.mp4"), "error", ("o.mp4",), writes=(),
                             precreate=("o.mp4",)),
    "report_folder_of_a_failed_run": Case(E("text_as_mp4", "--report", "{out}/new/rep"), "error", ("notes.mp4",),
                                          writes=(), precreate=()),
    "report_of_bad_input": Case(E("text_as_mp4", "--report", "{out}/rep"), "error", ("notes.mp4",), writes=(),
                                precreate=("rep/report.html",)),
    "report": Case(E("good", "--reference", "{in:good}", "--report", "{out}/rep"), "ok",
                   writes=("rep/report.html",), precreate=("rep/report.html",)),
}


def _prepare(tmp_path: Path, case: Case, name: str) -> Path:
    out = tmp_path / "out"
    out.mkdir()
    for p in case.precreate:
        (out / p).parent.mkdir(parents=True, exist_ok=True)
        (out / p).write_bytes(PRECIOUS)
    if name == "output_is_directory":
        (out / "adir").mkdir()
    return out


def _check(case: Case, run: Run, out: Path, before: dict, corpus_dir: Path, corpus_before: dict):
    ok = run.rc == 0 if case.expect == "either" else case.expect == "ok"
    if ok:
        assert run.rc == 0, run.stderr
        assert "Traceback" not in run.stderr and "error" not in run.stderr, run.stderr
        for w in case.writes:
            assert (out / w).is_file() and (out / w).read_bytes() != PRECIOUS, f"{w} not written"
        _assert_no_leftovers(out, before, set(case.writes))
    else:
        line = _assert_clean_failure(run)
        for w in case.words:
            assert w in line, line
        _assert_no_leftovers(out, before, set())
    assert _snapshot(corpus_dir) == corpus_before, "an input was changed"


@pytest.fixture(scope="module")
def corpus_root(corpus) -> Path:
    return corpus["good_mkv"].parent


KNOWN_EVALUATE: dict[str, str] = {}


def _params(cases: dict):
    out = []
    known = KNOWN if cases is STABILIZE else KNOWN_EVALUATE
    for name in cases:
        marks = [pytest.mark.xfail(strict=False, reason=known[name])] if name in known else []
        out.append(pytest.param(name, marks=marks, id=name))
    return out


@pytest.mark.parametrize("name", _params(STABILIZE))
def test_stabilize(name, corpus, corpus_root, tmp_path, capfd):
    case = STABILIZE[name]
    out = _prepare(tmp_path, case, name)
    if name == "log_of_another_clip":  # a valid log of the 10-frame clip, given to a 1-frame one
        assert main(["stabilize", str(corpus["good"]), str(out / "x.mp4"), "-q",
                     "--transforms", str(out / "t.jsonl")]) == 0
        (out / "x.mp4").unlink()
    argv = case.argv(corpus, out)
    if name == "output_is_input":
        (out / "o.mp4").write_bytes(corpus["good"].read_bytes())
    before, corpus_before = _snapshot(out), _snapshot(corpus_root)
    run = _run_main(argv, capfd)
    _check(case, run, out, before, corpus_root, corpus_before)


@pytest.mark.parametrize("name", _params(EVALUATE))
def test_evaluate(name, corpus, corpus_root, tmp_path, capfd):
    case = EVALUATE[name]
    out = _prepare(tmp_path, case, name)
    before, corpus_before = _snapshot(out), _snapshot(corpus_root)
    run = _run_main(case.argv(corpus, out), capfd)
    _check(case, run, out, before, corpus_root, corpus_before)


# ------------------------------------------------------------ pipes and signals


def _feed(fifo: Path, data: bytes) -> threading.Thread:
    def write():
        try:
            with open(fifo, "wb") as f:
                f.write(data)
        except (BrokenPipeError, OSError):
            pass

    t = threading.Thread(target=write, daemon=True)
    t.start()
    return t


def _release(fifo: Path, t: threading.Thread) -> None:
    """Unblock a writer still waiting for a reader (the run failed before reading)."""
    if t.is_alive():
        fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
        os.close(fd)
    t.join(10)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes")
@pytest.mark.parametrize("payload,expect", [("good", "ok"), ("text_as_mp4", "error")])
def test_named_pipe_source(corpus, tmp_path, capfd, payload, expect):
    fifo = tmp_path / "in.pipe"
    os.mkfifo(fifo)
    out = tmp_path / "out"
    out.mkdir()
    (out / "o.mp4").write_bytes(PRECIOUS)
    t = _feed(fifo, corpus[payload].read_bytes())
    try:
        run = _run_main(["stabilize", fifo, out / "o.mp4", "-q"], capfd)
    finally:
        _release(fifo, t)
    if expect == "ok":
        assert run.rc == 0, run.stderr
        assert len(read_frames(out / "o.mp4")) == N
    else:
        _assert_clean_failure(run)
        assert (out / "o.mp4").read_bytes() == PRECIOUS
    assert sorted(p.name for p in out.iterdir()) == ["o.mp4"]


def _clip_with_audio(path: Path, frames) -> Path:
    with av.open(str(path), "w") as out:
        vs = out.add_stream("libx264", rate=30)
        vs.width, vs.height, vs.pix_fmt = W, H, "yuv420p"
        aus = out.add_stream("aac", rate=16000, layout="mono")
        for i, img in enumerate(frames):
            f = av.VideoFrame.from_ndarray(img, format="bgr24")
            f.pts = i
            for p in vs.encode(f):
                out.mux(p)
        for p in vs.encode(None):
            out.mux(p)
        t = np.arange(int(16000 * len(frames) / 30)) / 16000
        for start in range(0, len(t), 1024):
            af = av.AudioFrame.from_ndarray((0.3 * np.sin(2 * np.pi * 440 * t[start:start + 1024]))
                                            .astype(np.float32)[None], format="fltp", layout="mono")
            af.sample_rate, af.pts = 16000, start
            for p in aus.encode(af):
                out.mux(p)
        for p in aus.encode(None):
            out.mux(p)
    return path


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes")
def test_named_pipe_source_keeps_its_audio(corpus, tmp_path, capfd):
    clip = _clip_with_audio(tmp_path / "a.mkv", read_frames(corpus["good"]))
    fifo = tmp_path / "in.pipe"
    os.mkfifo(fifo)
    t = _feed(fifo, clip.read_bytes())
    try:
        run = _run_main(["stabilize", fifo, tmp_path / "o.mp4", "-q"], capfd)
    finally:
        _release(fifo, t)
    assert run.rc == 0, run.stderr
    with av.open(str(tmp_path / "o.mp4")) as c:
        assert len(c.streams.audio) == 1
    assert run.lines == []


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes")
def test_named_pipe_with_two_pass_settings(corpus, tmp_path):
    fifo = tmp_path / "in.pipe"
    os.mkfifo(fifo)
    t = _feed(fifo, corpus["good"].read_bytes())
    try:
        p = subprocess.run([sys.executable, "-m", "steadyframe", "stabilize", str(fifo), str(tmp_path / "o.mp4"),
                            "-q", "--border", "crop"], capture_output=True, text=True, timeout=10)
    except subprocess.TimeoutExpired:
        pytest.fail("a two-pass run on a named pipe hangs")
    finally:
        _release(fifo, t)
    if p.returncode != 0:
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("steadyframe: error: "), p.stderr
    assert "Traceback" not in p.stderr


_KILL_AT_FRAME = """
import os, signal, sys
from steadyframe.io import _writer
sig = getattr(signal, sys.argv[1])
encode = _writer.VideoSink._encode
killed = []
def stop_at_frame_3(self, frame, pts):
    encode(self, frame, pts)
    if self.frames_written == 3 and not killed:  # once, though the panels video counts frames too
        killed.append(1)
        os.kill(os.getpid(), sig)
_writer.VideoSink._encode = stop_at_frame_3
from steadyframe.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("sig", [s for s in ("SIGTERM", "SIGHUP", "SIGINT") if hasattr(signal, s)])
def test_signal_during_render_leaves_nothing_behind(corpus, tmp_path, sig):
    """The signal arrives while the video and the panels are being encoded."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "o.mp4").write_bytes(PRECIOUS)
    p = subprocess.run([sys.executable, "-c", _KILL_AT_FRAME, sig, "stabilize", str(corpus["good"]),
                        str(out / "o.mp4"), "--panels", str(out / "p.mp4"), "--transforms", str(out / "t.jsonl")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 128 + getattr(signal, sig), (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("steadyframe: error: interrupted"), p.stderr
    assert (out / "o.mp4").read_bytes() == PRECIOUS
    assert sorted(x.name for x in out.iterdir()) == ["o.mp4"]  # no hidden .part file


_SECOND_SIGNAL_IN_CLEANUP = _KILL_AT_FRAME.replace("from steadyframe.cli import main", """
close_audio = _writer.VideoSink._close_audio
sent = []
def close_audio_after_another_signal(self):
    # pressed twice: the second arrives in the middle of abort(), before its unlink
    if not sent:
        sent.append(1)
        os.kill(os.getpid(), sig)
    close_audio(self)
_writer.VideoSink._close_audio = close_audio_after_another_signal
from steadyframe.cli import main""")


def test_a_second_signal_does_not_cut_the_clean_up_short(corpus, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    p = subprocess.run([sys.executable, "-c", _SECOND_SIGNAL_IN_CLEANUP, "SIGTERM", "stabilize", str(corpus["good"]),
                        str(out / "o.mp4"), "--panels", str(out / "p.mp4")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert list(out.iterdir()) == []


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP here")
def test_ignored_hangup_stays_ignored(corpus, tmp_path):
    """Started under ``nohup`` (SIGHUP ignored), a hangup does not stop the run."""
    out = tmp_path / "o.mp4"
    p = subprocess.run([sys.executable, "-c", _KILL_AT_FRAME, "SIGHUP", "stabilize", str(corpus["good"]), str(out),
                        "-q"], capture_output=True, text=True, timeout=120,
                       preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    assert p.returncode == 0, p.stderr
    assert len(read_frames(out)) == N


def test_closed_stdout_ends_quietly(corpus, tmp_path):
    """``steadyframe stabilize ... --json | head -c 0``: the reader is gone before the summary."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "steadyframe", "stabilize", str(corpus["good"]),
                            str(tmp_path / "o.mp4"), "--json"], stdout=w, stderr=subprocess.PIPE, text=True,
                           timeout=120)
    finally:
        os.close(w)
    assert p.stderr == ""
    assert p.returncode == 141
    assert len(read_frames(tmp_path / "o.mp4")) == N  # the work itself was done


def test_unexpected_error_is_one_line_and_debug_shows_the_traceback(corpus, tmp_path, capfd, monkeypatch):
    import steadyframe.api as api

    def broken(*a, **k):
        raise ZeroDivisionError("something nobody expected")

    monkeypatch.setattr(api, "stabilize", broken)
    run = _run_main(["stabilize", corpus["good"], tmp_path / "o.mp4", "-q"], capfd)
    assert run.rc == 1 and len(run.lines) == 1, run.stderr
    assert run.lines[0].startswith("steadyframe: error: internal error: ZeroDivisionError: something nobody")
    assert "--debug" in run.lines[0]
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "stabilize", str(corpus["good"]), str(tmp_path / "o.mp4"), "-q"])
    monkeypatch.setenv("STEADYFRAME_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["stabilize", str(corpus["good"]), str(tmp_path / "o.mp4"), "-q"])


def _serve_once(data: bytes):
    """The URL of a loopback server answering exactly one connection, its thread and its log."""
    port, t, served = serve_once(data)
    return f"http://127.0.0.1:{port}/clip.mkv", t, served


@pytest.mark.parametrize("extra", [
    pytest.param([], id="one-pass"),
    pytest.param(["--border", "crop"], id="two-pass"),
])
def test_http_source_is_opened_once(corpus, tmp_path, capfd, extra):
    url, t, served = _serve_once(corpus["good_mkv"].read_bytes())
    try:
        run = _run_main(["stabilize", url, tmp_path / "o.mp4", "-q", *extra], capfd)
    finally:
        if t.is_alive():  # the run failed before connecting: let the server go
            import socket

            try:
                socket.create_connection(("127.0.0.1", int(url.split(":")[2].split("/")[0])), timeout=1).close()
            except OSError:
                pass
        t.join(10)
    assert run.rc == 0, run.stderr
    assert served == [1]
    assert len(read_frames(tmp_path / "o.mp4")) == N
