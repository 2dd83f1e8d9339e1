"""Full-frame fill: uncovered pixels come from neighbouring frames, with no ghost of a moving object."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from steadyframe.fill import coverage, fill_uncovered

W, H = 160, 120
MAGENTA = np.array([255, 0, 255], np.uint8)


def _scene(seed=0):
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.integers(0, 255, (300, 400, 3), dtype=np.uint8), (0, 0), 3)
    return cv2.normalize(base, None, 40, 200, cv2.NORM_MINMAX)


def _translation(dx, dy):
    return np.array([[1.0, 0, dx], [0, 1.0, dy], [0, 0, 1.0]])


def _clip(n=15, seed=0):
    """Frames cut from a static scene at shaking offsets, a magenta square crossing it fast."""
    scene = _scene(seed)
    rng = np.random.default_rng(seed + 1)
    offsets = np.stack([rng.integers(-9, 10, n), rng.integers(-7, 8, n)], axis=1) + [120, 90]
    offsets[n // 2] = (120, 90)
    frames, objs = [], []
    for t in range(n):
        s = scene.copy()
        ox, oy = 100 + 14 * t, 85  # 14 px/frame along the top band of the view
        s[oy:oy + 16, ox:ox + 16] = MAGENTA
        objs.append((ox, oy))
        x, y = offsets[t]
        frames.append(s[y:y + H, x:x + W].copy())
    return scene, offsets, frames, objs


def _render(t, offsets, frames, **kw):
    """Output of frame t stabilized to the centre view (offset (120, 90)), neighbours from the other frames."""
    ref = np.array([120, 90])
    C = [_translation(*(offsets[0] - o)) for o in offsets]          # frame 0 -> frame t
    Wt = _translation(*(offsets[t] - ref))                             # frame t -> the reference view
    M = Wt @ C[t]
    order = sorted((j for j in range(len(frames)) if j != t), key=lambda j: abs(j - t))
    nb = [(frames[j], M @ np.linalg.inv(C[j])) for j in order]
    return fill_uncovered(frames[t], Wt, nb, **kw), Wt


def test_fill_keeps_the_full_view_and_matches_the_scene_in_the_band():
    scene, offsets, frames, objs = _clip()
    t = 2
    out, Wt = _render(t, offsets, frames)
    band = ~coverage((W, H), Wt)
    assert band.mean() > 0.05  # the correction uncovers a real band: the test is not vacuous
    truth = scene[90:90 + H, 120:120 + W].astype(int)
    ox, oy = objs[t]
    truth_t = scene.copy()
    truth_t[oy:oy + 16, ox:ox + 16] = MAGENTA
    truth_t = truth_t[90:90 + H, 120:120 + W].astype(int)
    err = np.abs(out.astype(int) - truth_t)[band]
    assert np.median(err) <= 2 and np.mean(err) < 6, (np.median(err), np.mean(err))
    assert (out.sum(axis=2) > 30).all()  # no black left anywhere


def test_no_ghost_of_the_moving_object_in_the_filled_band():
    scene, offsets, frames, objs = _clip()
    t = 2
    out, Wt = _render(t, offsets, frames)
    band = ~coverage((W, H), Wt)
    ox, oy = objs[t]
    where_now = np.zeros((H, W), bool)
    where_now[max(0, oy - 90):oy - 90 + 16, max(0, ox - 120):max(0, ox - 120 + 16)] = True
    magenta = np.all(np.abs(out.astype(int) - MAGENTA.astype(int)) < 60, axis=2)
    assert not (magenta & band & ~where_now).any()
    # the nearest frame alone would paint the square where it was a moment ago: the check bites
    nearest, _ = _render(t, offsets, frames, max_candidates=1)
    ghost = np.all(np.abs(nearest.astype(int) - MAGENTA.astype(int)) < 60, axis=2)
    assert (ghost & band & ~where_now).any()


def test_fill_without_neighbours_falls_back_to_replicated_edges():
    _, offsets, frames, _ = _clip()
    out = fill_uncovered(frames[0], _translation(9, 6), [])
    assert (out.sum(axis=2) > 30).all()


def test_stabilize_with_fill_keeps_zoom_one_and_the_default_jitter(shaky_clip, tmp_path):
    import steadyframe as sf
    from steadyframe.bench.jitter import residual_jitter_files
    from steadyframe.io import read_frames

    fill = sf.stabilize(shaky_clip["shaky"], tmp_path / "f.mp4", border="fill")
    base = sf.stabilize(shaky_clip["shaky"], tmp_path / "d.mp4")
    assert fill.summary["max_zoom"] == 1.0 and base.summary["max_zoom"] > 1.0
    jf = residual_jitter_files(tmp_path / "f.mp4", shaky_clip["ideal"]).rms_px
    jd = residual_jitter_files(tmp_path / "d.mp4", shaky_clip["ideal"]).rms_px
    assert jf <= 1.1 * jd, (jf, jd)
    def dark_edges(f):
        edge = np.concatenate([f[:2].reshape(-1, 3), f[-2:].reshape(-1, 3), f[:, :2].reshape(-1, 3),
                               f[:, -2:].reshape(-1, 3)])
        return np.mean(edge.astype(int).sum(1) < 40)

    black = sf.stabilize(shaky_clip["shaky"], tmp_path / "b.mp4", border="black")
    assert black.summary["max_zoom"] == 1.0
    shaky = [dark_edges(f) for f in read_frames(shaky_clip["shaky"])]
    filled = [dark_edges(f) for f in read_frames(tmp_path / "f.mp4")]
    bordered = [dark_edges(f) for f in read_frames(tmp_path / "b.mp4")]
    # no more dark edge than the picture itself has; the black border has plenty (the check bites)
    assert max(np.subtract(filled, shaky)) < 0.02
    assert max(np.subtract(bordered, shaky)) > 0.05


def test_live_stabilizer_fills_from_the_frames_it_has():
    from steadyframe.engine import Stabilizer

    _, offsets, frames, _ = _clip(20)
    big = [cv2.resize(f, (W * 2, H * 2)) for f in frames]
    st = Stabilizer(border="fill", lookahead=3, radius=6)
    outs = [o for f in big for o in st.push(f)] + st.flush()
    assert [o.index for o in outs] == list(range(20))
    assert all(o.zoom == 1.0 for o in outs)
    assert max((o.image.sum(axis=2) < 30).mean() for o in outs) < 0.005
