"""The worked example of docs/extending.md runs as printed, and the new smoother works everywhere."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from steadyframe.smoothing import SMOOTHERS

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


@pytest.fixture
def triangle():
    block = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)[0]
    assert "@SMOOTHERS.register(\"triangle\")" in block
    namespace: dict = {}
    exec(compile(block, str(DOC), "exec"), namespace)  # the example exactly as the page prints it
    try:
        yield namespace["TriangleSmoother"]
    finally:
        SMOOTHERS._items.pop("triangle", None)


def test_example_smoother_registers_smooths_and_streams(triangle):
    assert "triangle" in SMOOTHERS.names()
    n = 200
    t = np.arange(n, dtype=np.float64)
    pan = 0.8 * t
    path = np.stack([pan + 3.0 * np.sin(2.5 * t), -0.3 * t + 2.0 * np.cos(1.9 * t)], axis=1)
    sm = triangle(radius=10)
    out = sm.smooth(path)
    inner = slice(15, n - 15)
    truth = np.stack([pan, -0.3 * t], axis=1)
    assert np.abs(out[inner] - truth[inner]).max() < 0.5 < np.abs(path[inner] - truth[inner]).max()
    np.testing.assert_allclose(sm.causal(path, 10), out)          # full window ahead: the offline result
    assert not np.allclose(sm.causal(path, 2), out)              # a short lookahead is causal


def test_example_smoother_is_an_option_and_a_cli_choice(triangle, shaky_clip_lossless, tmp_path):
    import steadyframe as sf
    from steadyframe.bench.jitter import residual_jitter_files
    from steadyframe.cli import build_parser

    args = build_parser().parse_args(["stabilize", "in.mp4", "out.mp4", "--smoother", "triangle"])
    assert args.smoother == "triangle"
    out = tmp_path / "o.mkv"
    res = sf.stabilize(shaky_clip_lossless["shaky"], out, codec="ffv1", smoother="triangle", radius=8,
                       border="black")
    assert res.summary["passes"] == 1  # a window smoother and a border of lag 0: one decode
    before = residual_jitter_files(shaky_clip_lossless["shaky"], shaky_clip_lossless["ideal"]).rms_px
    after = residual_jitter_files(out, shaky_clip_lossless["ideal"]).rms_px
    assert after < 0.5 * before, (before, after)
