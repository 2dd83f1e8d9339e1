"""Property-based attack on ``steadyframe stabilize``'s options.

Every numeric flag the parser declares (found by walking the parser, so new
flags are attacked too) gets arbitrary values -- huge, negative, zero, NaN,
infinite -- mixed with arbitrary choices of the choice flags.  Each run must
either succeed (exit 0, the output decodes to every frame) or fail cleanly:
non-zero exit, one ``steadyframe: error:`` line that is not an internal
error, the existing output intact and no temporary file left.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from steadyframe.cli import build_parser, main
from steadyframe.io import read_frames

N = 8
PRECIOUS = b"an older output that a failed run must leave alone\n"
#: Channels that load a network: slow to start and not what this test is about.
_SKIP_CHOICES = {"aliked", "superpoint", "torch", "onnx"}


def _stabilize_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["stabilize"]


def _flags():
    numeric, choices = {}, {}
    for a in _stabilize_parser()._actions:
        if not a.option_strings:
            continue
        flag = max(a.option_strings, key=len)
        if a.type in (int, float):
            numeric[flag] = a.type
        elif a.choices and flag not in ("--preset",):
            keep = [c for c in a.choices if c not in _SKIP_CHOICES]
            if keep:
                choices[flag] = keep
    return numeric, choices


NUMERIC, CHOICES = _flags()

_ints = st.one_of(st.integers(-3, 64), st.integers(-10**12, 10**12),
                  st.sampled_from([0, 1, 2, 51, 52, 255, 256, 8192, 10000, 10001, 100000, 100001]))
_floats = st.one_of(st.floats(-3, 5), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, -0.0, 1.0, 1e-12, 0.3, 0.99, 4.0, 4.01, 200.0, 1e308]))


def _value(kind):
    return (_ints if kind is int else _floats).map(repr if kind is float else str)


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    from steadyframe.bench.synth import SynthSpec, synthesize, write_clip

    c = synthesize(SynthSpec(size=(64, 48), n_frames=N, path="pan", jitter="vibration", intensity="high", seed=9))
    return Path(write_clip(c, tmp_path_factory.mktemp("opts"), codec="h264")["shaky"])


@st.composite
def _argv(draw):
    picked = draw(st.lists(st.sampled_from(sorted(NUMERIC)), min_size=1, max_size=3, unique=True))
    args = []
    for flag in picked:
        args += [flag, draw(_value(NUMERIC[flag]))]
    for flag in draw(st.lists(st.sampled_from(sorted(CHOICES)), max_size=2, unique=True)):
        args += [flag, draw(st.sampled_from(CHOICES[flag]))]
    return args


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(extra=_argv())
def test_any_option_values_succeed_or_fail_in_one_line(clip, tmp_path, capfd, extra):
    out_dir = tmp_path / "run"
    out_dir.mkdir(exist_ok=True)
    for p in out_dir.iterdir():
        p.unlink()
    out = out_dir / "o.mkv"
    out.write_bytes(PRECIOUS)
    codec = ["--codec", "ffv1"] if "--codec" not in extra else []
    if "--codec" in extra:
        out = out_dir / {"h264": "o.mp4", "hevc": "o.mp4", "ffv1": "o.mkv", "mjpeg": "o.avi"}.get(
            extra[extra.index("--codec") + 1], "o.mkv")
        out.write_bytes(PRECIOUS)
    capfd.readouterr()
    try:
        rc = main(["stabilize", str(clip), str(out), "-q", *codec, *extra])
    except SystemExit as e:  # argparse: a value its type= refuses
        rc = e.code
    _, err = capfd.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    event("succeeded" if rc == 0 else "refused")
    if rc == 0:
        assert lines == [], err
        assert len(read_frames(out)) == N
        assert sorted(p.name for p in out_dir.iterdir()) == sorted({"o.mkv", out.name})
    else:
        assert len(lines) == 1 and lines[0].startswith("steadyframe: error: "), err
        assert "internal error" not in lines[0], lines[0]
        assert out.read_bytes() == PRECIOUS
        assert sorted(p.name for p in out_dir.iterdir()) == sorted({"o.mkv", out.name})


def test_the_attack_reaches_the_options_that_matter():
    """The parser walk finds the options the issue names (a renamed flag must not silently drop out)."""
    for flag in ("--radius", "--max-zoom", "--crf", "--analysis-width", "--lookahead", "--scale"):
        assert flag in NUMERIC or any(flag in a.option_strings for a in _stabilize_parser()._actions
                                      if a.type in (int, float)), flag
    assert "--smoother" in CHOICES and "--border" in CHOICES
