import json

import cv2
import numpy as np
import pytest

from steadyframe.bench.jitter import path_jitter, residual_jitter, residual_jitter_files
from steadyframe.bench.synth import SynthSpec, synthesize, write_clip
from steadyframe.types import InputError, OptionError

SMALL = (320, 180)


@pytest.fixture(scope="module")
def pan_clip():
    return synthesize(SynthSpec(size=SMALL, n_frames=36, path="pan", jitter="handheld",
                                intensity="high", seed=1))


def _zoom(size, z):
    w, h = size
    cx, cy = (w - 1) / 2, (h - 1) / 2
    return np.array([[z, 0, cx - z * cx], [0, z, cy - z * cy], [0, 0, 1.0]])


def test_ideal_vs_ideal_is_zero(pan_clip):
    r = residual_jitter(pan_clip.ideal_frames(), pan_clip.ideal_frames())
    assert r.rms_px < 0.02
    assert r.n_failed == 0 and r.per_frame.shape == (36,) and r.displacement.shape == (36, 2)


@pytest.mark.parametrize("kw", [
    dict(path="pan", jitter="handheld", intensity="high", seed=1),
    dict(path="zoom", jitter="vibration", intensity="medium", seed=2, noise=3.0, moving_object=True),
    dict(path="rotate", jitter="impacts", intensity="low", seed=3, low_light=True),
])
def test_shaky_vs_ideal_matches_path_jitter(kw):
    clip = synthesize(SynthSpec(size=SMALL, n_frames=32, **kw))
    r = residual_jitter(clip.shaky_frames(), clip.ideal_frames())
    pj = path_jitter(clip.jitter, SMALL)
    assert r.n_failed == 0
    assert abs(r.rms_px - pj) <= 0.05 * pj, (r.rms_px, pj)


def test_constant_zoom_is_not_jitter(pan_clip):
    Z = _zoom(SMALL, 1.1)
    zoomed = (cv2.warpAffine(f, Z[:2], SMALL, flags=cv2.INTER_LINEAR) for f in pan_clip.ideal_frames())
    r = residual_jitter(zoomed, pan_clip.ideal_frames())
    assert r.rms_px < 0.05
    assert path_jitter(np.repeat(Z[None], 36, 0), SMALL) < 1e-9


def test_perfect_stabiliser_with_black_borders(pan_clip):
    def perfect():
        for i, f in enumerate(pan_clip.shaky_frames()):
            yield cv2.warpAffine(f, np.linalg.inv(pan_clip.jitter[i])[:2], SMALL)

    r = residual_jitter(perfect(), pan_clip.ideal_frames())
    assert r.n_failed == 0 and r.rms_px < 0.05


def test_failed_frames_are_counted_and_excluded(pan_clip):
    rng = np.random.default_rng(0)

    def some_junk():
        for i, f in enumerate(pan_clip.shaky_frames()):
            yield rng.integers(0, 256, f.shape, dtype=np.uint8) if i in (5, 20) else f

    r = residual_jitter(some_junk(), pan_clip.ideal_frames())
    assert list(np.nonzero(r.failed)[0]) == [5, 20]
    assert np.isnan(r.per_frame[5]) and np.isfinite(r.rms_px)
    pj = path_jitter(pan_clip.jitter, SMALL)
    assert abs(r.rms_px - pj) < 0.1 * pj
    d = r.to_dict()
    json.dumps(d)
    assert d["n_failed"] == 2 and d["failed"][5] is True


def test_path_jitter_high_frequency_only():
    n = 120
    t = np.arange(n)
    M = np.repeat(np.eye(3)[None], n, 0)
    assert path_jitter(M, SMALL) == 0.0
    M[:, 0, 2] = 3.0 * np.sin(2 * np.pi * t / 3.0)  # 10 Hz at 30 fps, amplitude 3 px
    assert abs(path_jitter(M, SMALL) - 3.0 / np.sqrt(2)) < 0.05
    slow = np.repeat(np.eye(3)[None], n, 0)
    slow[:, 0, 2] = 20.0 * np.sin(2 * np.pi * t / 300.0)  # 0.1 Hz drift
    # 14 px RMS of drift leaves ~1 % (the Gaussian's response at 0.1 Hz)
    assert path_jitter(slow, SMALL) < 0.35
    ramp = np.repeat(np.eye(3)[None], n, 0)
    ramp[:, 1, 2] = 0.5 * t  # steady drift, 0.5 px/frame
    assert path_jitter(ramp, SMALL, ends="linear") < 1e-9
    assert path_jitter(ramp, SMALL) < 0.5  # nearest ends: the slope leaks near the ends only
    with pytest.raises(OptionError):
        path_jitter(M, SMALL, cutoff_frames=0)


def test_sizes_and_lengths(pan_clip):
    big = (cv2.resize(f, (640, 360)) for f in pan_clip.ideal_frames())
    r = residual_jitter(big, pan_clip.ideal_frames(stop=30))
    assert r.rms_px < 0.05 and r.info["n_compared"] == 30 and r.info["longer"] == "stabilized"
    wrong = (cv2.resize(f, (320, 240)) for f in pan_clip.ideal_frames())
    with pytest.raises(InputError):
        residual_jitter(wrong, pan_clip.ideal_frames())
    with pytest.raises(InputError):
        residual_jitter([], [])


def test_files(tmp_path):
    clip = synthesize(SynthSpec(size=SMALL, n_frames=20, jitter="vibration", intensity="medium", seed=4))
    paths = write_clip(clip, tmp_path, codec="ffv1")
    r = residual_jitter_files(paths["shaky"], paths["ideal"])
    pj = path_jitter(clip.jitter, SMALL)
    assert abs(r.rms_px - pj) <= 0.05 * pj
    assert r.info["n_stabilized"] == r.info["n_ideal"] == 20
    assert residual_jitter_files(paths["ideal"], paths["ideal"]).rms_px < 0.02
    with pytest.raises(InputError):
        residual_jitter_files(tmp_path / "missing.mp4", paths["ideal"])


def test_a_zoomed_output_is_registered_from_the_previous_frames_answer():
    """A cropped output (zoomed 1.12x) of a high-impacts pan, with a known misalignment left in
    each frame: ECC started from a shift alone can settle on a wrong optimum (tens of pixels off,
    correlation still high) on such frames; started also from the previous frame's answer it
    recovers the known jitter."""
    clip = synthesize(SynthSpec(size=SMALL, n_frames=60, path="pan", jitter="impacts", intensity="high", seed=5))
    Z = _zoom(SMALL, 1.12)
    rng = np.random.default_rng(0)
    left = [Z @ np.array([[1, 0, rng.normal(0, 0.7)], [0, 1, rng.normal(0, 0.7)], [0, 0, 1.0]]) for _ in clip.jitter]
    out = (cv2.warpPerspective(f, m, SMALL, flags=cv2.INTER_LINEAR) for f, m in zip(clip.ideal_frames(), left))
    r = residual_jitter(out, clip.ideal_frames())
    want = path_jitter(np.stack(left), SMALL)
    assert r.n_failed == 0
    assert abs(r.rms_px - want) <= 0.1 * want, (r.rms_px, want)
