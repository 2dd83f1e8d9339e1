"""The ``fit`` border policy: the zoom and the path chosen together, never a border.

Synthetic clips with exact motions give the residual jitter each plan leaves
(high-frequency misalignment against the ideal frames), so the trade-off the
policy makes is measured, not assumed.
"""

from __future__ import annotations

import numpy as np
import pytest

from steadyframe.bench.jitter import path_jitter
from steadyframe.bench.synth import SynthSpec, synthesize
from steadyframe.config import build_config
from steadyframe.engine import plan_clip
from steadyframe.fit_frame import FitBorder, _as_adjustment, shake
from steadyframe.render import make_border
from steadyframe.types import OptionError
from steadyframe.warp import required_zoom, zoom_matrix

SIZE = (320, 180)


def _clip(jitter="handheld", intensity="high", path="static", n=150, seed=3):
    return synthesize(SynthSpec(n_frames=n, size=SIZE, seed=seed, jitter=jitter, intensity=intensity, path=path))


def _shake(clip) -> np.ndarray:
    return np.einsum("nij,njk->nik", clip.shaky_path, np.linalg.inv(clip.ideal_path))


def _jitter(clip, plan) -> float:
    return path_jitter(np.einsum("nij,njk->nik", plan.correction, _shake(clip)), clip.size)


def _corners(W: np.ndarray) -> np.ndarray:
    w, h = SIZE
    pts = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    p = W @ pts
    return p[:, :2] / p[:, 2:]


@pytest.mark.parametrize("zoom_cost", [0.0, 0.1, 0.2])
@pytest.mark.parametrize("max_zoom", [1.5, 1.06])
def test_fit_keeps_every_output_corner_inside_every_frame(zoom_cost, max_zoom):
    clip = _clip()
    plan = plan_clip(clip.motions(), SIZE, build_config(border="fit", zoom_cost=zoom_cost, max_zoom=max_zoom))
    assert np.all(required_zoom(plan.correction, SIZE) <= 1.0 + 1e-6), required_zoom(plan.correction, SIZE).max()
    assert plan.zoom.min() >= 1.0 - 1e-9 and plan.zoom.max() <= max_zoom + 1e-9
    # not vacuous: the smoothed path alone would show a border, and the output is still corrected
    free = plan_clip(clip.motions(), SIZE, build_config(border="black"))
    assert required_zoom(free.correction, SIZE).max() > 1.1
    assert _jitter(clip, plan) < 0.9 * path_jitter(clip.jitter, SIZE)


def _breathing_motions(n=150, depth=0.06, seed=5):
    """A camera whose scale shakes (``depth`` at its peaks, a 12-frame period) over a handheld shake."""
    from steadyframe.trajectory import centre_matrix

    rng = np.random.default_rng(seed)
    log_scale = depth * np.sin(2 * np.pi * np.arange(n) / 12.0)
    T = centre_matrix(SIZE)
    out = []
    for i in range(1, n):
        m = np.eye(3)
        m[:2, :2] *= np.exp(log_scale[i] - log_scale[i - 1])
        m[:2, 2] = rng.normal(0.0, 1.5, 2)
        out.append(np.linalg.inv(T) @ m @ T)
    return np.stack(out)


@pytest.mark.parametrize("lookahead", [None, 60])
def test_the_zoom_cap_bounds_the_magnification_the_smoothed_paths_own_scale_included(lookahead, caplog):
    """Where the smoothed path shrinks or magnifies the frame itself (a camera whose scale shakes), the cap still
    holds for what the viewer sees, the program still solves (it follows the shake's scale where the cap needs it)
    and the reported zoom is the output's magnification; offline and in the model-predictive stream."""
    import logging

    from steadyframe.warp import linear_scale

    m, max_zoom = _breathing_motions(), 1.05
    free = plan_clip(m, SIZE, build_config(border="black"))
    own = linear_scale(free.correction)
    # not vacuous: the path alone shrinks some frames more than the cap could make up for, magnifies others past it
    assert own.min() < 1.0 / max_zoom and own.max() > max_zoom
    with caplog.at_level(logging.WARNING, logger="steadyframe.fit_frame"):
        plan = plan_clip(m, SIZE, build_config(border="fit", max_zoom=max_zoom, lookahead=lookahead))
    assert not [r for r in caplog.records if "did not solve" in r.getMessage()]
    seen = linear_scale(plan.correction)
    assert seen.max() <= max_zoom + 1e-6, seen.max()
    np.testing.assert_allclose(plan.zoom, seen, rtol=1e-9)
    assert np.all(required_zoom(plan.correction, SIZE) <= 1.0 + 1e-6)


@pytest.mark.parametrize("border,lookahead", [("adaptive", None), ("adaptive", 400), ("adaptive", 10),
                                               ("crop", None)])
def test_the_other_zoom_policies_keep_the_magnification_under_the_cap_too(border, lookahead):
    """``adaptive`` and ``crop`` (offline, streamed with their whole lag, and streamed short) do not zoom past the
    cap where the smoothed path's own scale already magnifies the frame, and still show no border."""
    from steadyframe.warp import linear_scale

    m, max_zoom = _breathing_motions(), 1.05
    plan = plan_clip(m, SIZE, build_config(border=border, max_zoom=max_zoom, lookahead=lookahead))
    seen = linear_scale(plan.correction)
    assert seen.max() <= max_zoom + 1e-6, seen.max()
    assert plan.zoom.max() > 1.01  # not vacuous: the policy zooms
    assert np.all(required_zoom(plan.correction, SIZE) <= 1.0 + 1e-3)


def test_a_higher_zoom_cost_trades_steadiness_for_field_of_view():
    clip = _clip("impacts", "high", "pan")
    runs = [plan_clip(clip.motions(), SIZE, build_config(border="fit", zoom_cost=c)) for c in (0.0, 0.3, 1.0)]
    zooms = [p.zoom.mean() for p in runs]
    jitters = [_jitter(clip, p) for p in runs]
    assert zooms[0] > zooms[1] + 0.005 > zooms[2] + 0.03 >= 1.0, zooms  # measured 1.242, 1.231, 1.197
    assert jitters[0] < jitters[1] < jitters[2], jitters  # 0.332, 0.345, 0.384


def test_the_default_is_fit_at_less_zoom_than_adaptive_and_as_steady():
    """The default zooms less than ``adaptive`` (the smoothed path at the zoom it needs) on every kind of shake,
    leaves about as much jitter where that zoom covers the path (measured 0.2 % more to 5.8 % less) and much
    less where it would need more than the 1.5 cap (there ``adaptive`` eases the path back)."""
    assert build_config().render.border == "fit"
    for jitter, intensity, path, most in (("handheld", "medium", "pan", 1.02), ("impacts", "high", "static", 1.08),
                                          ("vibration", "medium", "rotate", 1.08), ("handheld", "high", "static", 0.8)):
        clip = _clip(jitter, intensity, path)
        adaptive = plan_clip(clip.motions(), SIZE, build_config(border="adaptive"))
        default = plan_clip(clip.motions(), SIZE, build_config())
        assert default.zoom.mean() < adaptive.zoom.mean() - 0.005, (jitter, default.zoom.mean(), adaptive.zoom.mean())
        assert _jitter(clip, default) <= most * _jitter(clip, adaptive), (jitter, _jitter(clip, default))


@pytest.mark.parametrize("jitter,intensity,path,factor", [("handheld", "medium", "pan", 0.8),
                                                          ("handheld", "high", "static", 0.9)])
def test_under_a_binding_cap_fit_bends_the_path_more_smoothly_than_adaptive(jitter, intensity, path, factor):
    """Both at zoom 1.1 where the path needs more: bending it smoothly leaves less jitter than easing it."""
    clip = _clip(jitter, intensity, path)
    adaptive = plan_clip(clip.motions(), SIZE, build_config(border="adaptive", max_zoom=1.1))
    fit = plan_clip(clip.motions(), SIZE, build_config(border="fit", zoom_cost=0, max_zoom=1.1))
    assert adaptive.zoom.max() == pytest.approx(1.1) and fit.zoom.max() <= 1.1 + 1e-9
    assert _jitter(clip, fit) < factor * _jitter(clip, adaptive)


def _shifts(n, fx, fy):
    W = np.tile(np.eye(3), (n, 1, 1))
    t = np.arange(n, dtype=float)
    W[:, 0, 2], W[:, 1, 2] = fx(t), fy(t)
    return W


def test_a_path_that_fits_is_kept_and_only_zoomed():
    """Corrections that are shake at the smoother's time scale, no zoom cost: the smoothed path, zoomed just enough."""
    W = _shifts(120, lambda t: 4.0 * np.sin(t / 2.0), lambda t: 2.0 * np.cos(t / 3.0))
    out, zoom = make_border("fit", SIZE, zoom_cost=0.0, radius=30).plan(W)
    u = _as_adjustment(W, out, SIZE)
    # at most a quarter pixel of rotation (at the corners) or shift: the path is the smoothed one
    assert np.abs(u[:, 1]).max() * 0.5 * np.hypot(*SIZE) < 0.25
    assert np.abs(u[:, 2:]).max() < 0.25
    assert np.all(required_zoom(out, SIZE) <= 1.0 + 1e-6)
    need = required_zoom(W, SIZE)
    assert abs(zoom.max() - need.max()) < 0.005  # the least zoom that covers them
    zoomed = np.stack([zoom_matrix(z, SIZE) @ w for z, w in zip(zoom, W)])
    assert np.abs(_corners(out) - _corners(zoomed)).max() < 0.5


def test_corrections_slower_than_the_smoother_are_given_back_for_less_zoom_without_shake():
    """A slow drift is camera motion, not shake: following it saves zoom and adds no shake; shake is kept out."""
    fast = _shifts(150, lambda t: 4.0 * np.sin(t / 2.0), lambda t: 2.0 * np.cos(t / 3.0))
    slow = _shifts(150, lambda t: 4.0 * np.sin(t / 40.0), lambda t: 2.0 * np.cos(t / 50.0))
    policy = make_border("fit", SIZE, zoom_cost=1.0, radius=30)
    for W in (fast, slow):
        assert required_zoom(W, SIZE).max() == pytest.approx(1.0256, abs=1e-3)  # the same need
    out_fast, zoom_fast = policy.plan(fast)
    out_slow, zoom_slow = policy.plan(slow)
    assert zoom_fast.max() > 1.024  # measured 1.0256: the shake stays corrected
    assert zoom_slow.max() < 1.012  # measured 1.0090
    u = _as_adjustment(slow, out_slow, SIZE)
    assert np.abs(u[:, 2:]).max() > 3.0  # it followed the drift (4 px) ...
    added = shake(u[:, 2:], policy.time_scale)
    assert np.sqrt(np.mean(added ** 2)) < 0.05  # ... slowly: it adds no shake at its time scale (0.002 px)
    assert np.all(required_zoom(out_slow, SIZE) <= 1.0 + 1e-6)


def test_long_clips_are_solved_in_windows_without_a_seam():
    clip = _clip("handheld", "medium", "pan", n=400, seed=5)
    plan = plan_clip(clip.motions(), SIZE, build_config(border="black"))
    whole, whole_zoom = FitBorder(SIZE, radius=30, window=500).plan(plan.correction)
    windows, windows_zoom = FitBorder(SIZE, radius=30, window=150, overlap=40).plan(plan.correction)
    assert np.all(required_zoom(windows, SIZE) <= 1.0 + 1e-6)
    # the same path to within a slow drift (slow drift is free, and each window prices its zoom at its own
    # shake: 8.2 px at most at the corners) ...
    diff = (_corners(whole) - _corners(windows)).reshape(len(whole), -1)
    assert np.abs(diff).max() < 12.0
    # ... that never jumps at a seam (measured 0.17 px from one frame to the next) ...
    assert np.abs(np.diff(diff, axis=0)).max() < 0.25
    # ... as steady, at the same zoom
    jw = path_jitter(np.einsum("nij,njk->nik", whole, _shake(clip)), SIZE)
    jn = path_jitter(np.einsum("nij,njk->nik", windows, _shake(clip)), SIZE)
    assert jn <= 1.03 * jw
    assert abs(windows_zoom.mean() - whole_zoom.mean()) < 0.006


def test_a_bounded_lookahead_follows_the_plan_without_a_border():
    """A pipe read once (the default's 226 frames of lookahead) plans in the model-predictive form."""
    clip = _clip("handheld", "medium", "pan", n=400, seed=5)
    offline = plan_clip(clip.motions(), SIZE, build_config(border="fit"))
    streamed = plan_clip(clip.motions(), SIZE, build_config(border="fit", lookahead=226))
    assert np.all(required_zoom(streamed.correction, SIZE) <= 1.0 + 1e-6)
    # as steady, at the same zoom, and close to it frame by frame (a slow drift the lookahead cannot see
    # coming is followed a little later: measured 2.0 px at the corners at most)
    assert _jitter(clip, streamed) <= 1.05 * _jitter(clip, offline)
    assert abs(streamed.zoom.mean() - offline.zoom.mean()) < 0.005
    assert np.abs(_corners(offline.correction) - _corners(streamed.correction)).max() < 6.0
    assert not np.allclose(offline.correction, streamed.correction)  # it did run the stream


def test_a_failed_program_gives_the_adaptive_decision(monkeypatch):
    import steadyframe.fit_frame as ff

    clip = _clip()
    W = plan_clip(clip.motions(), SIZE, build_config(border="black")).correction
    monkeypatch.setattr(ff, "fit_corrections", lambda *a, **k: None)
    out, zoom = FitBorder(SIZE, radius=30).plan(W)
    want, want_zoom = make_border("adaptive", SIZE, radius=30).plan(W)
    assert np.abs(_corners(out) - _corners(want)).max() < 0.05
    np.testing.assert_allclose(zoom, want_zoom, rtol=1e-6)


@pytest.mark.parametrize("bad", [-0.1, 1.5, 101, True, "x"])
def test_an_absurd_zoom_cost_is_refused(bad):
    with pytest.raises(OptionError, match="zoom.cost"):
        build_config(border="fit", zoom_cost=bad)


def test_live_stabilizer_with_fit_keeps_its_latency_and_shows_no_border():
    from steadyframe import Stabilizer

    clip = _clip("handheld", "medium", "pan", n=80)
    stab = Stabilizer(border="fit", lookahead=30, radius=8)
    out = []
    for i, img in enumerate(clip.shaky_frames()):
        got = stab.push(img, i / 30)
        assert len(stab._buffer) <= stab.lookahead + 1
        out += got
        assert len(out) >= i + 1 - stab.lookahead  # no frame waits for more than the lookahead
    out += stab.flush()
    assert [o.index for o in out] == list(range(80))
    W = np.stack([o.correction for o in out])
    assert np.all(required_zoom(W, SIZE) <= 1.0 + 1e-6)
    assert max(o.zoom for o in out) > 1.0  # the shake needed some zoom: not vacuous


def test_a_short_lookahead_solves_every_program(caplog):
    """The frames a stream holds from its last step are fixed, not bound again: a held frame that touches a
    bound within the solver's tolerance must not make the next program infeasible (and fall back)."""
    import logging

    size = (640, 360)
    clip = synthesize(SynthSpec(n_frames=240, size=size, seed=300, jitter="handheld", intensity="high"))
    with caplog.at_level(logging.WARNING, logger="steadyframe.fit_frame"):
        plan = plan_clip(clip.motions(), size, build_config(border="fit", lookahead=60))
    assert not [r for r in caplog.records if "did not solve" in r.getMessage()]
    assert np.all(required_zoom(plan.correction, size) <= 1.0 + 1e-6)
    assert _jitter(clip, plan) < 0.5 * path_jitter(clip.jitter, size)
