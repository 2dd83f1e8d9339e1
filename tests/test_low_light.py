"""Low-light analysis frames: the light level picks the treatment, lamps are masked, jitter is removed."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from steadyframe.analysis import MotionAnalyzer, _Preprocessor, mask_light_sources
from steadyframe.bench import lowlight as L
from steadyframe.bench.photos import load_photo
from steadyframe.config import AnalysisConfig, build_config
from steadyframe.types import OptionError

W, H = 320, 240


@pytest.fixture(scope="module")
def scene():
    g = cv2.cvtColor(cv2.resize(load_photo("brick"), (W, H), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY)
    return g


def _dark(g, gain=0.12):
    return np.clip(g.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def _with_lamp(g, centre, r=10):
    # a lamp with corners (a tube behind a square shade) and its glare
    out = g.astype(np.float32)
    yy, xx = np.mgrid[0:g.shape[0], 0:g.shape[1]]
    d2 = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2
    out += 120.0 * np.exp(-d2 / (2 * (1.6 * r) ** 2))
    out[(abs(yy - centre[1]) <= r // 2) & (abs(xx - centre[0]) <= r)] = 255
    return np.clip(out, 0, 255).astype(np.uint8)


def _corners(g):
    c = cv2.goodFeaturesToTrack(g, 500, 0.01, 4)
    return np.zeros((0, 2)) if c is None else c.reshape(-1, 2)


def test_light_sources_are_masked_and_the_rest_kept(scene):
    dark = _dark(scene)
    lit = _with_lamp(dark, (160, 120))
    # within 8 px of the lamp's rim
    near = lambda pts: (np.abs(pts[:, 0] - 160) < 10 + 8) & (np.abs(pts[:, 1] - 120) < 5 + 8)
    assert near(_corners(lit)).any()          # the lamp's rim gives corners
    masked = mask_light_sources(lit)
    assert not near(_corners(masked)).any()
    far = np.hypot(*np.mgrid[0:H, 0:W][::-1] - np.array([160, 120])[:, None, None]) > 60
    assert np.array_equal(masked[far], lit[far])                # nothing else changes
    assert masked.max() < 200
    bright_sky = np.full((H, W), 250, np.uint8)
    assert mask_light_sources(bright_sky) is bright_sky         # a large bright area is scene


def test_dark_clip_gets_clahe_and_denoise_bright_one_does_not(scene):
    cfg = AnalysisConfig(scale=1.0)
    pre = _Preprocessor(cfg, W, H)
    out = pre(_dark(scene))
    assert pre.low_light
    clahe = cv2.createCLAHE(clipLimit=2.5, tileGridSize=(8, 8))
    assert np.array_equal(out, clahe.apply(cv2.GaussianBlur(_dark(scene), (5, 5), 0)))
    assert float(out.std()) > 2 * float(_dark(scene).std())     # contrast restored
    bright = _Preprocessor(cfg, W, H)
    assert np.array_equal(bright(scene), cv2.GaussianBlur(scene, (3, 3), 0))
    assert not bright.low_light


def test_light_decision_has_hysteresis(scene):
    from steadyframe.analysis import DARK_ENTER, DARK_LEAVE

    shifted = lambda d: np.clip(scene.astype(np.int16) + d, 0, 255).astype(np.uint8)
    a = shifted(int(DARK_ENTER - 5 - scene.mean()))     # darker than the entry bound
    b = shifted(int(DARK_LEAVE + 5 - scene.mean()))     # brighter than the exit bound
    assert a.mean() < DARK_ENTER and b.mean() > DARK_LEAVE   # a per-frame rule would flip every frame
    for first in (a, b):
        pre = _Preprocessor(AnalysisConfig(scale=1.0), W, H)
        states = []
        for i in range(40):
            pre(first if i % 2 == 0 else (b if first is a else a))
            states.append(pre.low_light)
        assert states[0] == (first is a)
        assert len(set(states)) == 1                     # the treatment never flickers


def test_low_light_setting_on_and_off(scene):
    base = dict(scale=1.0, target_width=400, denoise="gaussian", clahe=False, clahe_clip=3.0)
    off = _Preprocessor(SimpleNamespace(low_light="off", **base), W, H)
    assert np.array_equal(off(_dark(scene)), cv2.GaussianBlur(_dark(scene), (3, 3), 0))
    on = _Preprocessor(SimpleNamespace(low_light="on", **base), W, H)
    on(scene)
    assert on.low_light


def test_jolts_in_the_dark_with_a_moving_lamp_are_found():
    r = L.run_lowlight(None, size=(480, 272), n_frames=90, jitter="impacts")
    assert r["fallbacks"] >= 1          # the tracks were lost on the jolts
    assert r["exact_out"] < 0.2 * r["exact_in"]


def test_a_right_fit_on_few_noisy_tracks_is_kept_where_alignment_fails():
    """Fixed headlamp, seed 2, frame 67: 47 of 328 tracks (14 %, under the low-light floor)
    give the right motion, direct alignment finds no clear peak; the prediction was 31 px off."""
    r = L.run_lowlight(None, size=(480, 272), n_frames=90, jitter="impacts", lamp="fixed", seed=2)
    assert r["exact_out"] < 0.2 * r["exact_in"]


def test_default_removes_most_jitter_on_a_dark_clip_with_a_moving_lamp():
    clip = L.lamp_clip((320, 180), 60, 0)
    frames = list(L.lamp_frames(clip))
    an = MotionAnalyzer(build_config(), 320, 180)
    an.prepare(frames[0])
    assert an._pre.low_light
    r = L.run_lowlight(None, size=(320, 180), n_frames=60)
    assert r["exact_removed"] >= 0.5
    assert r["exact_out"] < 0.5 * r["exact_in"]


def test_a_headlamp_fixed_in_the_frame_does_not_hold_the_picture_still():
    """The robot's own lamp: its pool of light stays put while the scene shakes under it.

    Three 30 px jolts (frames 75-77) lose the tracks in the noise; direct alignment
    of the raw frames, lamp left out, has to find them (it used to settle on the
    lamp, and the output kept all of the input's jitter)."""
    r = L.run_lowlight(None, size=(480, 272), n_frames=90, jitter="impacts", lamp="fixed")
    assert r["clip"].endswith("lamp fixed")
    assert r["exact_out"] < 0.5 * r["exact_in"]
    with pytest.raises(OptionError, match="unknown lamp"):
        next(L.lamp_frames(L.lamp_clip((64, 48), 3, 0), lamp="torch"))


def test_cli_prints_the_lowlight_table(capsys):
    from steadyframe.cli import main

    assert main(["bench", "lowlight", "--frames", "20", "--size", "160x96", "--jitter", "impacts"]) == 0
    out = capsys.readouterr().out
    assert "synthetic lamp 160x96 impacts" in out and "removed" in out


def test_low_light_accepts_a_fit_on_a_smaller_share_of_noisy_pairs(scene):
    from steadyframe.analysis import LOW_LIGHT_INLIER_FACTOR
    from steadyframe.types import Correspondences, FitStatus

    rng = np.random.default_rng(0)
    good = rng.uniform(20, 300, (40, 2)).astype(np.float32)
    noise_src = rng.uniform(20, 300, (160, 2)).astype(np.float32)
    noise_dst = rng.uniform(20, 300, (160, 2)).astype(np.float32)
    pairs = Correspondences(np.r_[good, noise_src], np.r_[good + [2.0, -1.0], noise_dst], 200)
    share = 40 / 200                                    # 20 %: under the default 25 %, over 25 % x factor
    cfg = build_config(scale=1.0, fallback="identity")
    assert LOW_LIGHT_INLIER_FACTOR * cfg.fit.min_inlier_ratio < share < cfg.fit.min_inlier_ratio

    class Fixed:
        name = "fixed"

        def reset(self):
            pass

        def step(self, gray):
            return pairs

        def pair(self, a, b):
            return pairs

    for frame, low in ((scene, False), (_dark(scene), True)):
        an = MotionAnalyzer(cfg, W, H)
        an.channel = Fixed()
        an.analyze(frame, 0)
        rep = an.analyze(frame, 1)
        assert an._pre.low_light is low
        if low:
            assert rep.status == FitStatus.OK and np.allclose(rep.motion[:2, 2], [2.0, -1.0], atol=0.05)
        else:
            assert rep.status != FitStatus.OK and "too few inliers" in rep.reason
