"""Frame warping, crop zooms."""

from __future__ import annotations


import cv2
import numpy as np
import pytest

from steadyframe.types import OptionError
from steadyframe.warp import BORDERS, crop_zooms, required_zoom, warp_frame, zoom_matrix

W, H = 160, 120


def textured(w=W, h=H, c=3, seed=0):
    return np.random.default_rng(seed).integers(1, 255, (h, w, c), dtype=np.uint8)


def translation(dx, dy):
    return np.array([[1.0, 0, dx], [0, 1.0, dy], [0, 0, 1.0]])


def rotation(deg, cx, cy, tx=0.0, ty=0.0):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return translation(cx + tx, cy + ty) @ R @ translation(-cx, -cy)


def test_borders_tuple():
    assert BORDERS == ("black", "replicate", "reflect", "crop", "adaptive")
    with pytest.raises(OptionError):
        warp_frame(textured(), np.eye(3), border="smear")


@pytest.mark.parametrize("dx,dy", [(5, -3), (-7, 4), (0, 0)])
def test_integer_shift_is_exact(dx, dy):
    f = textured()
    out = warp_frame(f, translation(dx, dy))
    ys, xs = slice(max(0, -dy), H - max(0, dy)), slice(max(0, -dx), W - max(0, dx))
    yd, xd = slice(max(0, dy), H - max(0, -dy)), slice(max(0, dx), W - max(0, -dx))
    np.testing.assert_array_equal(out[yd, xd], f[ys, xs])
    if dx > 0:
        assert (out[:, :dx] == 0).all()  # black border


def test_rotation_maps_points():
    f = np.zeros((H, W), np.float32)
    x0, y0 = 110.0, 40.0
    yy, xx = np.mgrid[0:H, 0:W]
    f[:] = np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * 2.0 ** 2))
    M = rotation(30, (W - 1) / 2, (H - 1) / 2, 3.5, -2.0)
    out = warp_frame(f, M)
    m = out / out.sum()
    got = np.array([(m * xx).sum(), (m * yy).sum()])
    want = (M @ [x0, y0, 1.0])[:2]
    np.testing.assert_allclose(got, want, atol=0.05)


def test_perspective_uses_warp_perspective():
    f = textured()
    M = np.array([[1.05, 0.02, -4], [0.01, 0.97, 3], [2e-4, -1e-4, 1.0]])
    want = cv2.warpPerspective(f, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    np.testing.assert_array_equal(warp_frame(f, M), want)


def test_border_modes():
    f = textured()
    M = rotation(10, 80, 60, 12, 9)
    black = warp_frame(f, M, "black")
    assert black[0, 0].tolist() == [0, 0, 0]
    rep = warp_frame(f, M, "replicate")
    np.testing.assert_array_equal(
        rep, cv2.warpAffine(f, M[:2], (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    ref = warp_frame(f, M, "reflect")
    want = cv2.warpAffine(f, M[:2], (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    assert np.abs(ref.astype(int) - want).max() <= 1  # fixed-point rounding after padding
    np.testing.assert_array_equal(warp_frame(f, M, "crop"), rep)
    np.testing.assert_array_equal(warp_frame(f, M, "adaptive"), rep)


def test_out_and_gray():
    f = textured()
    out = np.empty_like(f)
    r = warp_frame(f, translation(2, 1), out=out)
    assert r is out
    with pytest.raises(ValueError):
        warp_frame(f, np.eye(3), out=np.empty((H, W), np.uint8))
    g = f[..., 0].copy()
    assert warp_frame(g, translation(1, 1)).shape == g.shape


def test_zoom_matrix():
    Z = zoom_matrix(1.5, (W, H))
    c = np.array([(W - 1) / 2, (H - 1) / 2, 1.0])
    np.testing.assert_allclose(Z @ c, c)
    np.testing.assert_allclose((Z @ [c[0] + 10, c[1] - 4, 1])[:2], [c[0] + 15, c[1] - 6])


@pytest.mark.parametrize("dx,dy", [(0, 0), (10, 5), (-20, 0), (0, 30), (-3.5, -7.25)])
def test_required_zoom_translation_closed_form(dx, dy):
    s = required_zoom(translation(dx, dy)[None], (W, H))[0]
    assert s == pytest.approx(max(W / (W - 2 * abs(dx)), H / (H - 2 * abs(dy))), rel=1e-12)


def _fits(corr, s, size):
    w, h = size
    M = np.linalg.inv(zoom_matrix(s, size) @ corr)
    pts = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [-0.5, h - 0.5, 1], [w - 0.5, h - 0.5, 1]]) @ M.T
    xy = pts[:, :2] / pts[:, 2:]
    e = 1e-9
    return np.all((xy[:, 0] >= -0.5 - e) & (xy[:, 0] <= w - 0.5 + e) & (xy[:, 1] >= -0.5 - e) & (xy[:, 1] <= h - 0.5 + e))


def test_required_zoom_rotation_and_perspective_is_tight():
    corr = np.stack([rotation(5, 79.5, 59.5, 4, -3),
                     np.array([[1.02, 0.03, -3], [-0.01, 0.99, 2], [1e-4, 2e-4, 1.0]]),
                     np.eye(3), zoom_matrix(1.3, (W, H))])
    s = required_zoom(corr, (W, H))
    assert s[2] == 1.0 and s[3] == 1.0
    for c, si in zip(corr, s):
        assert _fits(c, si, (W, H))
        if si > 1:
            assert not _fits(c, si * (1 - 1e-6), (W, H))


def test_required_zoom_impossible():
    assert np.isinf(required_zoom(translation(W, 0)[None], (W, H))[0])


def _corrections(n=60, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    out = []
    for i in t:
        out.append(rotation(rng.normal(0, 1.5), 79.5, 59.5, rng.normal(0, 4) + 3 * np.sin(i / 5), rng.normal(0, 3)))
    return np.array(out)


@pytest.mark.parametrize("mode", ["crop", "adaptive"])
def test_crop_zooms_remove_borders(mode):
    corr = _corrections()
    req = required_zoom(corr, (W, H))
    z = crop_zooms(corr, (W, H), mode=mode, max_zoom=2.0, radius=8)
    assert np.all(z >= req - 1e-12) and np.all(z <= 2.0)
    if mode == "crop":
        assert np.all(z == req.max())
    else:
        assert np.abs(np.diff(z)).sum() < np.abs(np.diff(req)).sum()
    white = np.full((H, W), 255, np.uint8)
    for M in (zoom_matrix(zi, (W, H)) @ c for zi, c in zip(z, corr)):
        out = warp_frame(white, M, "black")
        assert (out[1:-1, 1:-1] == 255).all()


def test_crop_zooms_clipped():
    corr = _corrections()
    z = crop_zooms(corr, (W, H), mode="crop", max_zoom=1.01)
    assert np.all(z == 1.01)
    za = crop_zooms(corr, (W, H), mode="adaptive", max_zoom=1.01, radius=0)
    assert np.all(za <= 1.01) and np.all(za >= 1.0)
    with pytest.raises(OptionError):
        crop_zooms(corr, (W, H), mode="wide")


# --------------------------------------------------------------------------- I420 planes

from steadyframe.warp import chroma_matrix, warp_i420  # noqa: E402


def _i420(h=48, w=64, seed=0):
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(16, 236, (h * 3 // 2, w), dtype=np.uint8), (3, 3), 0)


def test_chroma_matrix_is_luma_warp_in_chroma_coordinates():
    a = np.deg2rad(7.0)
    M = np.array([[1.1 * np.cos(a), -np.sin(a), 3.0], [np.sin(a), 0.9 * np.cos(a), -5.0], [1e-4, 0.0, 1.0]])
    A = np.array([[2.0, 0.0, 0.0], [0.0, 2.0, 0.5], [0.0, 0.0, 1.0]])  # chroma -> luma position (4:2:0 left)
    np.testing.assert_allclose(A @ chroma_matrix(M), M @ A, atol=1e-12)
    T = np.array([[1.0, 0.0, 6.0], [0.0, 1.0, -4.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(chroma_matrix(T)[:2, 2], [3.0, -2.0])


def test_warp_i420_shifts_every_plane_exactly():
    h, w = 48, 64
    yuv = _i420(h, w)
    T = np.array([[1.0, 0.0, 4.0], [0.0, 1.0, 2.0], [0.0, 0.0, 1.0]])
    out = warp_i420(yuv, T, "black")
    Y, Yo = yuv[:h], out[:h]
    np.testing.assert_array_equal(Yo[2:, 4:], Y[:-2, :-4])
    assert (Yo[:2] == 16).all() and (Yo[:, :4] == 16).all()
    n = (h // 2) * (w // 2)
    for k in range(2):
        src = yuv.reshape(-1)[h * w + k * n: h * w + (k + 1) * n].reshape(h // 2, w // 2)
        dst = out.reshape(-1)[h * w + k * n: h * w + (k + 1) * n].reshape(h // 2, w // 2)
        np.testing.assert_array_equal(dst[1:, 2:], src[:-1, :-2])
        assert (dst[:1] == 128).all() and (dst[:, :2] == 128).all()
    # the uncovered corner decodes to black
    assert (cv2.cvtColor(out, cv2.COLOR_YUV2BGR_I420)[0, 0] == 0).all()


def test_warp_i420_matches_bgr_warp_and_keeps_borders_policy():
    h, w = 90, 120  # h % 4 == 2: chroma planes do not start on a row of the packed array
    rng = np.random.default_rng(1)
    smooth = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), (0, 0), 3.0)
    yuv = cv2.cvtColor(cv2.normalize(smooth, None, 0, 255, cv2.NORM_MINMAX), cv2.COLOR_BGR2YUV_I420)
    bgr = cv2.cvtColor(yuv, cv2.COLOR_YUV2BGR_I420)
    a = np.deg2rad(4.0)
    M = np.array([[np.cos(a), -np.sin(a), 3.3], [np.sin(a), np.cos(a), -2.6], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(warp_i420(yuv, M)[:h], warp_frame(yuv[:h], M, fill=16))
    for border in ("black", "replicate", "reflect"):
        got = cv2.cvtColor(warp_i420(yuv, M, border), cv2.COLOR_YUV2BGR_I420).astype(int)
        ref = warp_frame(bgr, M, border).astype(int)
        # what 4:2:0 itself loses: the BGR warp taken to I420 and back
        floor = cv2.cvtColor(cv2.cvtColor(ref.astype(np.uint8), cv2.COLOR_BGR2YUV_I420),
                             cv2.COLOR_YUV2BGR_I420).astype(int)
        err = np.abs(got - ref)[10:-10, 10:-10].mean()
        lost = np.abs(floor - ref)[10:-10, 10:-10].mean()
        assert err <= 1.1 * lost + 0.25, (border, err, lost)
    with pytest.raises(ValueError):
        warp_i420(yuv[:-1], M)
