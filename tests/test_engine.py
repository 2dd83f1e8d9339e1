"""The streaming core: every way of running gives the same corrections.

``tests/data/engine_golden.npz`` holds, for one deterministic synthetic clip
(40 frames, 480x270, high vibration on a pan), the inter-frame motions and the
corrections that the previous implementation (three separate loops: offline
two-pass, offline one-pass and live) produced for the black border with the
default smoother, ``smoother=kalman``, an explicit lookahead and the live
stabilizer, and for ``border=crop``, ``border=adaptive`` and the ``uav``
preset.  Feeding the same motions to the one engine must give the same
corrections, within 0.01 px anywhere in the frame.  The crop policies have
changed on purpose (the least zoom the path needs, the path eased to fit it,
instead of the zoom of the worst frame): for them the test pins the fix, no
border in any frame at no more zoom than before.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from steadyframe.config import build_config
from steadyframe.engine import PathFollower, Stabilizer, file_lookahead, one_pass_lookahead, plan_clip
from steadyframe.warp import required_zoom, zoom_matrix

GOLDEN = np.load(Path(__file__).parent / "data" / "engine_golden.npz")
SIZE = tuple(int(v) for v in GOLDEN["size"])

RUNS = {
    "default": dict(preset="default", border="black"),
    "kalman": dict(preset="default", smoother="kalman", border="black"),
    "lookahead5": dict(preset="default", lookahead=5, radius=10, border="black"),
    "live": dict(preset="realtime", lookahead=3),
}
CROPPED = {
    "crop": dict(preset="default", border="crop"),
    "adaptive": dict(preset="default", border="adaptive"),
    "uav": dict(preset="uav", border="crop"),
}


def _corner_error(a: np.ndarray, b: np.ndarray) -> float:
    w, h = SIZE
    pts = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1], [w / 2, h / 2, 1]], float).T
    pa, pb = a @ pts, b @ pts
    return float(np.abs(pa[:, :2] / pa[:, 2:] - pb[:, :2] / pb[:, 2:]).max())


def _follow(cfg, motions, lookahead, *, zoom=False):
    f = PathFollower(cfg, SIZE, lookahead)
    steps = f.push(None)
    for m in motions[1:]:
        steps += f.push(m)
    steps += f.flush()
    assert [s.index for s in steps] == list(range(len(motions)))
    W = np.stack([s.correction for s in steps])
    return (W, np.array([s.zoom for s in steps])) if zoom else W


@pytest.mark.parametrize("name", list(RUNS))
def test_engine_reproduces_previous_corrections(name):
    opts = dict(RUNS[name])
    cfg = build_config(opts.pop("preset"), **opts)
    motions = GOLDEN[f"{name}_motions"]
    want = GOLDEN[name]
    if name == "live":
        got = _follow(cfg, motions, 3)
    else:
        la = one_pass_lookahead(cfg)
        got = _follow(cfg, motions, la)  # what a file run does: one pass when it can, else the whole clip
        if la is None:
            plan = plan_clip(motions[1:], SIZE, cfg)
            np.testing.assert_allclose(plan.correction, got, atol=1e-9)
    assert _corner_error(got, want) < 0.01, name


@pytest.mark.parametrize("name", list(CROPPED))
def test_crop_policies_show_no_border_at_no_more_zoom_than_before(name):
    opts = dict(CROPPED[name])
    cfg = build_config(opts.pop("preset"), **opts)
    motions = GOLDEN[f"{name}_motions"]
    got, zoom = _follow(cfg, motions, None, zoom=True)
    assert np.all(required_zoom(got, SIZE) <= 1.0 + 1e-6)
    before = GOLDEN[f"{name}_zoom"]
    if name == "adaptive":  # a zoom that follows the lightly smoothed path: within a hair of before
        assert zoom.max() <= before.max() * 1.01 and np.abs(np.diff(zoom)).max() < 0.01
    else:
        assert zoom.max() <= before.max() + 1e-6, (zoom.max(), before.max())


def test_crop_eases_the_path_only_where_the_zoom_cannot_cover_it():
    """Where the smoothed path fits the least zoom, crop keeps it exactly (up to the zoom)."""
    from steadyframe.warp import zoom_matrix

    cfg_black = build_config(border="black")
    cfg_crop = build_config(border="crop")
    motions = GOLDEN["default_motions"]
    black = _follow(cfg_black, motions, None)
    crop, zooms = _follow(cfg_crop, motions, None, zoom=True)
    z = zooms[0]
    unzoomed = np.linalg.inv(zoom_matrix(z, SIZE))[None] @ crop
    same = np.array([_corner_error(a[None], b[None]) < 1e-6 for a, b in zip(unzoomed, black)])
    fits = required_zoom(black, SIZE) <= z
    assert same[fits].all()
    assert same.mean() > 0.5  # most of this clip fits the least zoom: the test is not vacuous


def test_window_smoother_stream_equals_whole_clip_plan():
    """Offline, a lookahead of the smoother's lag gives exactly the whole-clip plan."""
    cfg = build_config(radius=8, border="black")
    motions = GOLDEN["default_motions"]
    whole = _follow(cfg, motions, None)
    streamed = _follow(cfg, motions, one_pass_lookahead(cfg))
    assert one_pass_lookahead(cfg) == 8
    np.testing.assert_allclose(streamed, whole, atol=1e-9)


def _shaky_motions(n=120, amp=6.0, seed=1):
    rng = np.random.default_rng(seed)
    out = [np.eye(3)]
    for i in range(1, n):
        m = np.eye(3)
        m[0, 2] = amp * np.sin(i * 1.3) + rng.normal(0, 1.5)
        m[1, 2] = amp * np.cos(i * 0.7) + rng.normal(0, 1.5)
        th = np.deg2rad(rng.normal(0, 0.4))
        m[:2, :2] = [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
        out.append(m)
    return np.stack(out)


@pytest.mark.parametrize("border", ["crop", "adaptive", "fit"])
@pytest.mark.parametrize("lookahead", [0, 3, 10, 40])
def test_crop_and_adaptive_keep_borders_out_with_a_bounded_lookahead(border, lookahead):
    cfg = build_config(border=border, max_zoom=3.0, lookahead=lookahead, radius=10)
    W, zoom = _follow(cfg, _shaky_motions(), lookahead, zoom=True)
    need = required_zoom(W, SIZE)
    assert np.all(need <= 1.0 + 1e-6), need.max()
    assert zoom.max() > 1.01  # the shake needed a zoom: the test is not vacuous
    if border == "crop":
        assert np.all(np.diff(zoom) >= -1e-6)  # a crop never zooms back out mid-clip


@pytest.mark.parametrize("border", ["crop", "adaptive", "fit"])
@pytest.mark.parametrize("lookahead", [None, 0, 10, 40])
def test_no_border_even_where_the_weak_path_needs_more_than_max_zoom(border, lookahead):
    """A zoom cap below what the shake needs: the correction is eased towards none, never a border."""
    cfg = build_config(border=border, max_zoom=1.02, lookahead=lookahead, radius=10)
    motions = _shaky_motions()
    W, zoom = _follow(cfg, motions, lookahead, zoom=True)
    assert zoom.max() <= 1.02 + 1e-9
    assert np.all(required_zoom(W, SIZE) <= 1.0 + 1e-6), required_zoom(W, SIZE).max()
    # not vacuous: the cap was binding, and the output is still corrected, not the input zoomed
    free, _ = _follow(build_config(border="black", lookahead=lookahead, radius=10), motions, lookahead, zoom=True)
    assert required_zoom(free, SIZE).max() > 1.1
    unzoomed = np.linalg.inv(zoom_matrix(zoom.max(), SIZE))[None] @ W
    assert np.mean([_corner_error(w[None], np.eye(3)[None]) > 0.5 for w in unzoomed]) > 0.5


def test_stabilizer_holds_at_most_lookahead_plus_one_frames():
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (72, 96, 3), dtype=np.uint8)
    stab = Stabilizer(lookahead=4, radius=4)
    seen = []
    for i in range(30):
        out = stab.push(np.roll(base, i % 3, axis=1), i / 30)
        assert len(stab._buffer) <= stab.lookahead + 1
        seen += [o.index for o in out]
        assert stab.last_report is not None and stab.last_report.index == i
    seen += [o.index for o in stab.flush()]
    assert seen == list(range(30)) and stab.frames_in == 30


def test_bad_settings_fail_at_construction_not_at_the_first_frame():
    from steadyframe.types import OptionError

    with pytest.raises(OptionError):
        Stabilizer(channel="no-such-channel")
    with pytest.raises(OptionError):
        Stabilizer(border="no-such-border")


def _paths(n, radius=10, seed=1):
    """Smoothed and lightly smoothed corrections of a shaky clip of ``n`` frames."""
    motions = _shaky_motions(max(n, 1), seed=seed)[:n]
    strong = _follow(build_config(border="black", radius=radius), motions, None)
    weak = _follow(build_config(border="black", radius=radius // 2), motions, None)
    return strong, weak


@pytest.mark.parametrize("n", [1, 2, 7, 60, 400])
@pytest.mark.parametrize("max_zoom", [1.5, 1.02])
@pytest.mark.parametrize("slack", [0, 16])
def test_adaptive_stream_with_its_lag_gives_the_whole_clip_plan(n, max_zoom, slack):
    """With ``lag`` (+ slack) corrections ahead, the adaptive policy decides each frame as its
    whole-clip plan does, never later than that lookahead; with a cap the shake exceeds too."""
    from steadyframe.render import make_border

    strong, weak = _paths(n)
    policy = make_border("adaptive", SIZE, max_zoom=max_zoom, radius=10)
    want, want_zoom = policy.plan(strong, weak)
    lookahead = policy.lag + slack
    stream = policy.stream(lookahead)
    got = []
    for k, (s, w) in enumerate(zip(strong, weak)):
        got += stream.push(s, w)
        assert len(got) >= k + 1 - lookahead  # frame i is out by the push of frame i + lookahead
    got += stream.flush()
    assert len(got) == n
    np.testing.assert_allclose(np.stack([g[0] for g in got]), want, atol=1e-9)
    np.testing.assert_allclose([g[1] for g in got], want_zoom, atol=1e-12)
    if n == 400 and max_zoom == 1.5:
        assert want_zoom.max() - want_zoom.min() > 0.01  # the zoom did follow the path: not vacuous


def test_adaptive_stream_shorter_than_its_lag_plans_with_the_radius_that_fits():
    """A lookahead below the policy's lag gets the whole-clip plan of the largest radius whose lag
    fits it, decided within that lookahead; too short even for radius 1, the per-frame rule."""
    from steadyframe.render import make_border

    strong, weak = _paths(300)
    policy = make_border("adaptive", SIZE, radius=10)
    assert policy.lag == 60
    fitting = make_border("adaptive", SIZE, radius=4)  # lag 24; radius 5 would need 28
    assert fitting.lag == 24
    want, want_zoom = fitting.plan(strong, weak)
    stream = policy.stream(25)
    got = []
    for k, (s, w) in enumerate(zip(strong, weak)):
        got += stream.push(s, w)
        assert len(got) >= k + 1 - 25
    got += stream.flush()
    np.testing.assert_allclose(np.stack([g[0] for g in got]), want, atol=1e-9)
    np.testing.assert_allclose([g[1] for g in got], want_zoom, atol=1e-12)
    assert want_zoom.max() - want_zoom.min() > 0.01  # not vacuous: the zoom moved
    assert type(policy.stream(7)).__name__ == "_FitStream"  # radius 1 needs 8 frames


def test_a_lookahead_short_of_the_policy_lag_still_gives_a_planned_smooth_zoom():
    """Offline-exact paths (the lookahead covers their window) and the rest for the border policy:
    its zoom ramps over several frames where the per-frame rule jumps at once, and no border shows."""
    from steadyframe.render import make_border

    cfg = build_config(radius=10, border="adaptive")  # path lag 10, adaptive lag 60
    motions = _shaky_motions(300)
    W, zoom = _follow(cfg, motions, 35, zoom=True)
    strong, weak = _paths(300)
    want, want_zoom = make_border("adaptive", SIZE, radius=4).plan(strong, weak)  # lag 24 <= 35 - 10
    assert _corner_error(W, want) < 0.01
    np.testing.assert_allclose(zoom, want_zoom, atol=1e-6)
    assert np.all(required_zoom(W, SIZE) <= 1.0 + 1e-6)
    rise = zoom.max() - zoom.min()
    assert rise > 0.01 and np.abs(np.diff(zoom)).max() < 0.25 * rise


def test_adaptive_stream_memory_stays_bounded():
    from steadyframe.render import make_border

    strong, weak = _paths(1500)
    policy = make_border("adaptive", SIZE, radius=10)
    stream = policy.stream(policy.lag + 16)
    held = 0
    for s, w in zip(strong, weak):
        stream.push(s, w)
        held = max(held, max(len(v) for v in stream._s.values()))
    assert held <= 2 * policy.lag + 256 + 16, held


def test_adaptive_file_run_is_one_pass_with_the_whole_clip_result():
    """The adaptive border policy looks a bounded number of frames ahead, so a file is decoded once
    with the plan the whole clip would give (up to the rounding of the share search)."""
    cfg = build_config(border="adaptive")
    la = one_pass_lookahead(cfg)
    assert la is not None and la == 30 + 4 * 30 + 4 * 15 + 16
    cfg = build_config(radius=10, border="adaptive")
    motions = _shaky_motions(300)
    whole, zw = _follow(cfg, motions, None, zoom=True)
    one, zo = _follow(cfg, motions, one_pass_lookahead(cfg), zoom=True)
    assert _corner_error(one, whole) < 0.01
    np.testing.assert_allclose(zo, zw, atol=1e-9)
    assert np.all(required_zoom(one, SIZE) <= 1.0 + 1e-6)


def test_default_file_run_plans_the_whole_clip_and_a_pipe_holds_as_many_frames_as_adaptive():
    """The default (``fit``) plans a file in windows of the whole clip (two passes); a pipe read once
    looks as far ahead as ``adaptive`` does and plans in the model-predictive form."""
    cfg = build_config()
    assert cfg.render.border == "fit"
    assert file_lookahead(cfg) is None
    assert one_pass_lookahead(cfg) == one_pass_lookahead(build_config(border="adaptive")) == 226


