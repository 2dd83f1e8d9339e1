"""Shared fixtures: small synthetic shaky clips with exact ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from steadyframe.bench.synth import SynthSpec, synthesize, write_clip

REAL_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def make_clip(folder: Path, *, codec="h264", **spec) -> dict:
    """Write a synthetic clip into ``folder``; returns paths plus the clip."""
    defaults = dict(photo="astronaut", size=(480, 270), n_frames=60, path="pan", jitter="vibration",
                    intensity="high", seed=3)
    defaults.update(spec)
    clip = synthesize(SynthSpec(**defaults))
    paths = write_clip(clip, folder, codec=codec)
    return {"clip": clip, **{k: Path(v) for k, v in paths.items()}}


@pytest.fixture(scope="session")
def shaky_clip(tmp_path_factory) -> dict:
    """A 480x270, 60-frame h264 clip with high vibration on a slow pan."""
    return make_clip(tmp_path_factory.mktemp("clip"))


@pytest.fixture(scope="session")
def shaky_clip_lossless(tmp_path_factory) -> dict:
    """The same kind of clip, ffv1 (lossless) so re-renders can be compared exactly."""
    return make_clip(tmp_path_factory.mktemp("clip_ffv1"), codec="ffv1", n_frames=40)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
