"""The tripod: the lock smoother held at a settable reference frame, offline, streamed and end to end."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

import steadyframe.engine as engine
from steadyframe.bench.synth import SynthSpec, synthesize, write_clip
from steadyframe.compat import vidstab_options
from steadyframe.config import SmoothConfig
from steadyframe.io import read_frames
from steadyframe.smoothing import LockSmoother, SMOOTHERS
from steadyframe.types import OptionError

N = 25


@pytest.fixture
def path(rng):
    return np.cumsum(rng.normal(size=(N, 4)), axis=0)


@pytest.mark.parametrize("ref", [0, 7, N - 1])
def test_offline_every_frame_gets_the_reference(path, ref):
    out = LockSmoother(radius=9, reference=ref).smooth(path)
    np.testing.assert_array_equal(out, np.repeat(path[ref:ref + 1], N, axis=0))


def test_reference_past_the_end_locks_to_the_last_frame(path):
    np.testing.assert_array_equal(LockSmoother(reference=10 * N).smooth(path), np.repeat(path[-1:], N, axis=0))


@pytest.mark.parametrize("ref,lookahead", [(7, 7), (7, 12), (0, 0), (3, 20)])
def test_a_lookahead_reaching_the_reference_gives_the_offline_path(path, ref, lookahead):
    sm = LockSmoother(reference=ref)
    assert sm.lag == ref
    np.testing.assert_array_equal(sm.causal(path, lookahead), sm.smooth(path))


def test_a_short_lookahead_follows_the_latest_frame_until_the_reference_is_seen(path):
    out = LockSmoother(reference=10).causal(path, 3)
    for t in range(N):
        np.testing.assert_array_equal(out[t], path[min(10, t + 3)])


def test_bad_reference_is_an_option_error():
    for bad in (-1, 2.5, True, "3"):
        with pytest.raises(OptionError, match="reference"):
            LockSmoother(reference=bad)


# --------------------------------------------------------------------------- end to end


def _shift(a: np.ndarray, b: np.ndarray) -> float:
    """Translation (px) registering grey frame ``b`` to ``a``, on the inner half of the frame."""
    h, w = a.shape
    win = (slice(h // 4, 3 * h // 4), slice(w // 4, 3 * w // 4))
    (dx, dy), _ = cv2.phaseCorrelate(np.float32(a[win]), np.float32(b[win]))
    return float(np.hypot(dx, dy))


def _grey(frames):
    return [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(np.float64) for f in frames]


@pytest.fixture(scope="module")
def static_clip(tmp_path_factory):
    spec = SynthSpec(photo="astronaut", size=(320, 180), n_frames=30, path="static", jitter="handheld",
                     intensity="high", seed=5)
    return write_clip(synthesize(spec), tmp_path_factory.mktemp("tripod"), codec="ffv1")


def _registered_to(frames, ref):
    g = _grey(frames)
    return [_shift(g[ref], g[i]) for i in range(len(g))]


def _with_reference(monkeypatch, ref):
    """Make the engine build the lock smoother with ``reference=ref`` (until SmoothConfig carries it)."""
    real = engine.make_smoother

    def make(cfg: SmoothConfig):
        if cfg.method == "lock":
            return LockSmoother(radius=cfg.radius, reference=ref)
        return real(cfg)

    monkeypatch.setattr(engine, "make_smoother", make)


def _has_reference_setting() -> bool:
    return "reference" in {f.name for f in dataclasses.fields(SmoothConfig)}


@pytest.mark.parametrize("tripod", [1, 12])
def test_locked_output_registers_to_the_reference_frame(static_clip, tmp_path, monkeypatch, tripod):
    """vid.stab's tripod=N: every output frame shows what frame N showed (black border: nothing eased)."""
    import steadyframe as sf

    ref = tripod - 1
    shaky = read_frames(static_clip["shaky"])
    before = _registered_to(shaky, ref)
    assert np.median(before) > 2.0  # the shake is there to remove
    if _has_reference_setting():
        opts = vidstab_options(f"tripod={tripod}")
    else:  # the engine builds smoothers from SmoothConfig, which does not carry the reference yet
        _with_reference(monkeypatch, ref)
        opts = vidstab_options("tripod=1")
    assert opts["smoother"] == "lock"
    out = tmp_path / "locked.mkv"
    sf.stabilize(static_clip["shaky"], out, codec="ffv1", **{**opts, "border": "black"})
    after = _registered_to(read_frames(out), ref)
    assert max(after) < 0.35, np.round(after, 2)
    if ref:  # registered to frame N, not to the first frame
        assert before[0] > 1.0


def test_tripod_with_the_crop_border_stays_locked(tmp_path):
    import steadyframe as sf

    spec = SynthSpec(photo="astronaut", size=(320, 180), n_frames=30, path="static", jitter="handheld",
                     intensity="medium", seed=5)
    clip = write_clip(synthesize(spec), tmp_path / "clip", codec="ffv1")
    opts = vidstab_options("tripod=1")
    assert opts == {"smoother": "lock", "border": "crop", "reference": 0}
    res = sf.stabilize(clip["shaky"], tmp_path / "tripod.mkv", codec="ffv1", **opts)
    after = _registered_to(read_frames(tmp_path / "tripod.mkv"), 0)
    assert max(after) < 0.35, np.round(after, 2)
    assert res.summary["max_zoom"] < 1.5  # covered by the crop, not pushed to the zoom limit


def test_lock_is_registered():
    assert SMOOTHERS.get("lock") is LockSmoother
