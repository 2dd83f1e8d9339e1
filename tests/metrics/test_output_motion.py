"""Roughness and jitter measured on frames: synthetic clips whose centre track is known."""

import cv2
import numpy as np
import pytest

from steadyframe.metrics import (OutputMotion, flat_border_mask, hf_jitter_of_track,
                                 roughness_from_frames, roughness_of_track)
from steadyframe.types import InputError


@pytest.fixture(scope="module")
def scene(photo):
    gray = cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)
    return cv2.resize(gray, (900, 640), interpolation=cv2.INTER_CUBIC)


def _clip(scene, path, size=(640, 360)):
    """Frames viewing ``scene`` with the content displaced by path[k] (x, y) px."""
    w, h = size
    out = []
    for dx, dy in path:
        M = np.float32([[1, 0, dx - 120], [0, 1, dy - 120]])
        out.append(cv2.warpAffine(scene, M, (w, h), flags=cv2.INTER_LINEAR))
    return out


def _shaky_path(n=40, seed=1):
    rng = np.random.default_rng(seed)
    pan = np.arange(n)[:, None] * np.array([1.2, -0.4])
    return pan + rng.normal(0.0, 1.5, (n, 2))


def test_track_definitions_known_values():
    pan = np.arange(10)[:, None] * np.array([2.0, -1.0])
    assert roughness_of_track(pan) == pytest.approx(0.0, abs=1e-12)
    assert hf_jitter_of_track(pan) == pytest.approx(0.0, abs=1e-9)
    # alternating +-1 px in x: second difference is +-4 px/frame^2 everywhere
    alt = np.column_stack([np.where(np.arange(60) % 2, 1.0, -1.0), np.zeros(60)])
    assert roughness_of_track(alt) == pytest.approx(4.0)
    assert hf_jitter_of_track(alt) == pytest.approx(1.0, rel=0.1)


def test_roughness_of_a_known_path(scene):
    path = _shaky_path()
    res = roughness_from_frames(_clip(scene, path))
    truth = roughness_of_track(path)
    assert truth > 2.0
    assert res["roughness_px"] == pytest.approx(truth, rel=0.03, abs=0.05)
    assert res["hf_jitter_px"] == pytest.approx(hf_jitter_of_track(path), rel=0.05, abs=0.05)
    assert res["failed_pairs"] == 0 and res["frames"] == len(path)


def test_steady_pan_has_no_roughness(scene):
    path = np.arange(30)[:, None] * np.array([1.7, 0.6])
    om = OutputMotion()
    for f in _clip(scene, path):
        om.push(f)
    assert np.allclose(om.shifts, np.diff(path, axis=0), atol=0.2)
    assert om.roughness < 0.15
    assert om.hf_jitter < 0.15


def _with_borders(frames, kind):
    """Borders that move every frame: black (with compression-like noise) or replicated."""
    rng = np.random.default_rng(5)
    out, masks = [], []
    for k, f in enumerate(frames):
        f = f.copy()
        b = 12 + (k * 7) % 23
        if kind == "black":
            f[:, :b] = rng.integers(0, 4, f[:, :b].shape)
            f[-b:, :] = rng.integers(0, 4, f[-b:, :].shape)
        else:
            f[:, :b] = f[:, b:b + 1]
            f[-b:, :] = f[-b - 1:-b, :]
        m = np.ones(f.shape, bool)
        m[:, :b] = False
        m[-b:, :] = False
        out.append(f)
        masks.append(m)
    return out, masks


@pytest.mark.parametrize("kind", ["black", "replicated"])
def test_moving_borders_do_not_bias_it(scene, kind):
    path = _shaky_path(seed=3)
    frames, masks = _with_borders(_clip(scene, path), kind)
    truth = roughness_of_track(path)
    auto = roughness_from_frames(frames)
    given = roughness_from_frames(frames, masks)
    for res in (auto, given):
        assert res["roughness_px"] == pytest.approx(truth, rel=0.03, abs=0.05)
    # a still camera with a moving border: the border's motion is not the camera's
    still, smasks = _with_borders(_clip(scene, np.zeros((30, 2))), kind)
    assert roughness_from_frames(still)["roughness_px"] < 0.1
    assert roughness_from_frames(still, smasks)["roughness_px"] < 0.1


def test_flat_border_mask_finds_black_and_replicated_edges():
    rng = np.random.default_rng(0)
    g = rng.integers(40, 220, (60, 80)).astype(np.uint8)
    g = cv2.GaussianBlur(g, (0, 0), 0.6) * 0 + g  # keep texture
    g[:, :7] = rng.integers(0, 3, (60, 7))             # black with noise, left
    g[:, -5:] = g[:, -6:-5]                            # replicated, right
    m = flat_border_mask(g)
    assert not m[:, :7].any() and not m[:, -5:].any()
    assert m[5:-5, 9:-7].mean() > 0.97


def test_untextured_pairs_are_counted_as_failed():
    om = OutputMotion()
    for _ in range(4):
        om.push(np.full((90, 160), 100, np.uint8))
    assert om.failed == 3 and om.roughness == 0.0


def test_bad_input():
    om = OutputMotion()
    om.push(np.zeros((90, 160), np.uint8))
    with pytest.raises(InputError, match="frame 1 is"):
        om.push(np.zeros((80, 160), np.uint8))
    with pytest.raises(InputError, match="valid mask"):
        om.push(np.zeros((90, 160), np.uint8), np.ones((10, 10), bool))
    with pytest.raises(InputError, match="at least 2 frames"):
        roughness_from_frames([np.zeros((90, 160), np.uint8)])


def test_faint_texture_everywhere_is_not_taken_for_a_border(scene):
    """A low-contrast wall is flat step to step, yet it is picture, and it registers."""
    faint = (128 + 0.06 * (scene.astype(np.float32) - 128)).astype(np.uint8)
    path = _shaky_path(n=20, seed=7)
    frames = _clip(faint, path)
    assert (np.abs(np.diff(frames[0].astype(int), axis=1)) <= 3).mean() > 0.9
    res = roughness_from_frames(frames)
    assert res["failed_pairs"] == 0
    assert res["roughness_px"] == pytest.approx(roughness_of_track(path), rel=0.1)



@pytest.mark.parametrize("jitter", ["vibration", "impacts"])
def test_a_moving_lamp_over_a_dark_scene_does_not_hide_the_shake(jitter):
    """The scene shakes; a saturated lamp with its glow and light pool moves on its own.

    The measure follows the scene's known shake (a phase correlation that
    weighs the lamp's smooth glow like texture measured 6.4 px for 3.4).
    """
    from steadyframe.bench.jitter import path_jitter
    from steadyframe.bench.lowlight import lamp_clip, lamp_frames

    clip = lamp_clip((320, 180), 90, 0, jitter=jitter)
    res = roughness_from_frames(lamp_frames(clip))
    exact = path_jitter(clip.jitter, clip.size, ends="linear")
    assert exact > 3.0
    assert res["failed_pairs"] == 0
    assert res["hf_jitter_px"] == pytest.approx(exact, rel=0.1)
