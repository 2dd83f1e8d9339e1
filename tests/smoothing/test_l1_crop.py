"""The L1-optimal path under the crop constraint: the window stays inside every frame, the shake goes."""

from __future__ import annotations

import numpy as np
import pytest

from steadyframe.config import build_config
from steadyframe.engine import plan_clip
from steadyframe.smoothing.l1_crop import PAPER_WEIGHTS, CropPathStream, crop_constrained_path
from steadyframe.warp import required_zoom, zoom_matrix

SIZE = (320, 180)


def _motions(n=120, pan=1.0, amp=3.0, seed=2, rot=0.3):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(1, n):
        m = np.eye(3)
        th = np.deg2rad(rot * np.sin(0.9 * i) + rng.normal(0, 0.05))
        m[:2, :2] = [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
        m[0, 2] = pan + amp * np.sin(2.1 * i) + rng.normal(0, 0.3)
        m[1, 2] = amp * np.cos(1.7 * i) + rng.normal(0, 0.3)
        out.append(m)
    return np.stack(out)


def _output_centre_track(W, motions):
    """Where the content at frame 0's centre appears in each output frame."""
    from steadyframe.trajectory import accumulate

    C = accumulate(motions)
    c = np.array([(SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2, 1.0])
    p = np.einsum("nij,njk,k->ni", W, C, c)
    return p[:, :2] / p[:, 2:]


@pytest.mark.parametrize("dof", ["similarity", "affine", "translation"])
def test_crop_window_inside_every_frame_and_shake_removed(dof):
    m = _motions()
    W = crop_constrained_path(m, SIZE, 0.85, dof=dof, window=50, overlap=15)
    assert W.shape == (len(m) + 1, 3, 3)
    assert np.all(required_zoom(W, SIZE) <= 1.0 + 1e-6)  # every corner of every frame inside
    track = _output_centre_track(W, m)
    raw = _output_centre_track(np.tile(np.eye(3), (len(W), 1, 1)), m)
    d2_out = np.abs(np.diff(track, 2, axis=0)).sum()
    d2_raw = np.abs(np.diff(raw, 2, axis=0)).sum()
    assert d2_out < 0.1 * d2_raw, (d2_out, d2_raw)


def test_model_predictive_stream_keeps_the_window_inside_with_its_latency():
    m = _motions(90)
    st = CropPathStream(SIZE, 0.85, lookahead=8)
    out = st.push(None)
    for i, mi in enumerate(m, start=1):
        got = st.push(mi)
        assert [j for j, _ in got] == ([i - 8] if i >= 8 else [])
        out += got
    out += st.flush()
    assert [j for j, _ in out] == list(range(len(m) + 1))
    W = np.stack([w for _, w in out])
    assert np.all(required_zoom(W, SIZE) <= 1.0 + 1e-6)
    track = _output_centre_track(W, m)
    raw = _output_centre_track(np.tile(np.eye(3), (len(W), 1, 1)), m)
    assert np.abs(np.diff(track, 2, axis=0)).sum() < 0.25 * np.abs(np.diff(raw, 2, axis=0)).sum()


def test_a_steady_pan_comes_out_as_a_steady_pan():
    m = _motions(100, pan=2.0, amp=0.0, rot=0.0)
    m[:, :2, 2] = [2.0, 0.0]  # exactly 2 px/frame, nothing else
    m[:, :2, :2] = np.eye(2)
    W = crop_constrained_path(m, SIZE, 0.9, window=100)
    v = np.diff(_output_centre_track(W, m), axis=0)
    # the camera's own velocity, at the output's zoom, on every frame
    np.testing.assert_allclose(v, np.tile([2.0 / 0.9, 0.0], (len(v), 1)), atol=1e-6)


def test_a_slowly_turning_camera_is_followed_not_held_still():
    """Camera motion slower than the smoother's radius is intended: the window follows it (no kinks)."""
    m = _motions(150, pan=0.0, amp=0.0, rot=0.0)
    t = np.arange(1, 150)
    m[:, :2, 2] = np.stack([1.5 * np.sin(t / 25.0), 0.0 * t], axis=1)  # a slow sway, 0.9 px/frame at most
    m[:, :2, :2] = np.eye(2)
    raw = _output_centre_track(np.tile(zoom_matrix(1 / 0.85, SIZE), (150, 1, 1)), m)   # sways 88 px
    W = crop_constrained_path(m, SIZE, 0.85, window=150)
    track = _output_centre_track(W, m)
    # the output sways as the camera does, within what the Gaussian path takes off such a sway (measured 5.9 px) ...
    assert np.abs(track - raw).max() < 10.0
    assert np.abs(np.diff(track, 2, axis=0)).max() <= np.abs(np.diff(raw, 2, axis=0)).max()  # ... and no harder
    # the paper's weights hold the view still as long as the crop allows (measured 27.6 px off)
    held = _output_centre_track(crop_constrained_path(m, SIZE, 0.85, window=150, weights=PAPER_WEIGHTS), m)
    assert np.abs(held - raw).max() > 20.0


def test_engine_runs_l1_with_a_fixed_or_automatic_crop_offline_and_live():
    m = _motions(80)
    for opts in (dict(crop_ratio=0.9), dict(), dict(lookahead=6)):
        plan = plan_clip(m, SIZE, build_config(smoother="l1", border="black", **opts))
        assert np.all(required_zoom(plan.correction, SIZE) <= 1.0 + 1e-6)
        assert plan.zoom.min() > 1.0
    fixed = plan_clip(m, SIZE, build_config(smoother="l1", crop_ratio=0.9, border="black"))
    # the corrections are the crop zoom composed with an update transform of scale ~1
    inner = np.linalg.inv(zoom_matrix(1 / 0.9, SIZE))[None] @ fixed.correction
    scale = np.sqrt(np.abs(np.linalg.det(inner[:, :2, :2])))
    assert np.all(np.abs(scale - 1) <= 0.021)
    # and the reported zoom is the one applied: the crop's, times the update's own scale
    np.testing.assert_allclose(fixed.zoom, scale / 0.9, rtol=1e-9)


def test_a_window_highs_leaves_unsolved_at_first_is_solved_by_its_interior_point_method(caplog):
    """On these motions (a synthetic clip's, high impacts) HiGHS' default choice stops with
    status "Not Set" on two windows at a crop of 1/1.17; the program is then solved by HiGHS'
    interior point method instead of falling back to no correction."""
    import logging
    from pathlib import Path

    data = np.load(Path(__file__).parents[1] / "data" / "l1_highs_unsolved.npz")
    size = tuple(int(v) for v in data["size"])
    with caplog.at_level(logging.WARNING, logger="steadyframe.smoothing.l1_crop"):
        W = crop_constrained_path(data["motions"], size, 1 / 1.17, window=60, overlap=20)
    assert not [r for r in caplog.records if "failed" in r.getMessage()]
    assert np.all(required_zoom(W, size) <= 1.0 + 1e-3)  # every frame's window inside its frame
