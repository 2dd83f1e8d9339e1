import math

import cv2
import numpy as np
import pytest

from steadyframe.metrics import (PSNR_CAP, compare_series, content_region, edge_density,
                                 interframe_series, itf, mse, psnr, psnr_capped, sharpness,
                                 ssim)
from steadyframe.types import InputError


def test_identical_frames(photo):
    assert mse(photo, photo) == 0.0
    assert psnr(photo, photo) == math.inf
    assert psnr_capped(photo, photo) == PSNR_CAP == 100.0
    assert ssim(photo, photo) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("offset", [1, 5, 20])
def test_constant_offset(photo, offset):
    a = np.clip(photo.astype(np.int16), 0, 255 - offset).astype(np.uint8)
    b = a + np.uint8(offset)
    assert mse(a, b) == pytest.approx(offset ** 2)
    assert psnr(a, b) == pytest.approx(10 * math.log10(255 ** 2 / offset ** 2))
    # data_range only changes the peak
    assert psnr(a, b, data_range=1000) == pytest.approx(10 * math.log10(1000 ** 2 / offset ** 2))


def test_gaussian_noise_psnr(photo):
    rng = np.random.default_rng(0)
    sigma = 5.0
    base = np.clip(photo.astype(np.float64), 30, 225)  # no clipping of the noise
    noisy = base + rng.normal(0, sigma, base.shape)
    expected = 10 * math.log10(255 ** 2 / sigma ** 2)
    assert abs(psnr(base, noisy) - expected) < 0.2
    assert ssim(base, noisy) < 0.99


def test_mask_excludes_pixels(photo):
    a = photo.copy()
    b = photo.copy()
    b[:, :40] = 0  # a black border in b only
    mask = np.ones(a.shape[:2], bool)
    mask[:, :40] = False
    assert mse(a, b) > 0
    assert mse(a, b, mask=mask) == 0.0
    assert psnr(a, b, mask=mask) == math.inf
    assert mse(a, b, mask="auto") == 0.0
    assert ssim(a, b, mask="auto") == pytest.approx(1.0)
    assert ssim(a, b) < 0.9


def test_ssim_full_mask_equals_unmasked(photo):
    rng = np.random.default_rng(1)
    b = np.clip(photo + rng.normal(0, 10, photo.shape), 0, 255)
    full = np.ones(photo.shape[:2], bool)
    assert ssim(photo, b, mask=full) == pytest.approx(ssim(photo, b), rel=1e-12)


def test_gray_and_colour_agree_for_gray_content(photo):
    g = cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY)
    rgb = np.repeat(g[:, :, None], 3, axis=2)
    assert mse(g, g + 0.0 + 3) == pytest.approx(mse(rgb, rgb + 3.0))
    assert ssim(g, g) == pytest.approx(ssim(rgb, rgb))


def test_shift_keeps_edge_density_and_blur_lowers_sharpness(big_photo):
    from metrics_helpers import window
    a = window(big_photo)
    b = window(big_photo, dx=7, dy=-5)
    ea, eb = edge_density(a), edge_density(b)
    assert 0.02 < ea < 0.5
    assert abs(ea - eb) / ea < 0.05
    assert sharpness(b) == pytest.approx(sharpness(a), rel=0.05)
    blurred = cv2.GaussianBlur(a, (0, 0), 2.0)
    assert sharpness(blurred) < 0.3 * sharpness(a)
    assert edge_density(blurred) < edge_density(a)


def test_edge_density_and_sharpness_of_uniform_frame():
    flat = np.full((50, 60, 3), 128, np.uint8)
    assert edge_density(flat) == 0.0
    assert sharpness(flat) == 0.0


def test_edge_density_ignores_border_outline():
    b = np.full((60, 80, 3), 128, np.uint8)
    b[:, :20] = 0  # black border: its outline is an edge
    assert edge_density(b) > 0
    assert edge_density(b, mask="auto") == 0.0


def test_interframe_series_and_itf(photo):
    frames = [photo, photo, np.clip(photo.astype(int) + 5, 0, 255).astype(np.uint8)]
    s = interframe_series(iter(frames))  # a generator works
    assert set(s) == {"mse", "psnr", "ssim"}
    assert all(v.shape == (2,) for v in s.values())
    assert s["mse"][0] == 0 and s["psnr"][0] == math.inf and s["ssim"][0] == pytest.approx(1)
    assert s["psnr"][1] == pytest.approx(psnr(frames[1], frames[2]))
    assert itf(frames) == pytest.approx((100.0 + s["psnr"][1]) / 2)
    assert itf(frames, cap=None) == math.inf
    assert "ssim" not in interframe_series(frames, include_ssim=False)


def test_compare_series(photo):
    stab = [photo, np.clip(photo.astype(int) + 4, 0, 255).astype(np.uint8)]
    res = compare_series(stab, [photo, photo], mask=None)
    assert res["mse"].shape == (2,)
    assert res["mse"][0] == 0 and res["psnr"][0] == math.inf
    assert res["psnr"][1] == pytest.approx(psnr(stab[1], photo))


def test_bad_inputs(photo):
    small = photo[:100, :120]
    with pytest.raises(InputError, match="differ in size"):
        mse(photo, small)
    with pytest.raises(InputError, match="needs at least 2 frames"):
        interframe_series([photo])
    with pytest.raises(InputError, match="needs at least 2 frames"):
        itf([])
    with pytest.raises(InputError, match="same size"):
        interframe_series([photo, photo, small])
    with pytest.raises(InputError, match="differ in length"):
        compare_series([photo, photo], [photo])
    with pytest.raises(InputError, match="selects no pixels"):
        mse(photo, photo, mask=np.zeros(photo.shape[:2], bool))
    with pytest.raises(InputError, match="SSIM needs"):
        ssim(photo[:8, :8], photo[:8, :8])
    with pytest.raises(InputError, match="single"):
        interframe_series(photo)
    with pytest.raises(InputError):
        mse(np.zeros((4, 4, 4)), np.zeros((4, 4, 4)))


def test_compare_series_default_ignores_black_border(photo):
    stab = photo.copy()
    stab[:, :25] = 0  # fill left by the stabilizer
    res = compare_series(np.stack([stab, stab]), np.stack([photo, photo]))  # (N, H, W, 3) stacks
    assert (res["mse"] == 0).all() and (res["psnr"] == math.inf).all()
    assert compare_series([stab], [photo], mask=None)["mse"][0] > 0


def test_interframe_series_auto_mask(photo):
    bright = (photo // 2 + 100).astype(np.uint8)     # no dark picture at the edges
    a = bright.copy()
    a[:, -30:] = 0
    s = interframe_series([a, bright], mask="auto")
    assert s["mse"][0] == 0.0
    assert interframe_series([a, bright], mask=None)["mse"][0] > 0


def test_bgr_luma_and_frame_objects():
    from types import SimpleNamespace
    checker = (np.indices((40, 40)).sum(axis=0) % 2 * 200).astype(np.float64)
    blue = np.zeros((40, 40, 3))
    blue[:, :, 0] = checker  # channel 0 is blue
    assert sharpness(blue) == pytest.approx(sharpness(0.114 * checker))
    frame = SimpleNamespace(image=blue.astype(np.uint8), index=0)  # like steadyframe.io.Frame
    assert mse(frame, blue) == 0.0


def test_measures_over_the_content_region_ignore_a_black_border(big_photo):
    """The same picture with and without a black border measures the same."""
    pic = cv2.resize(big_photo, (200, 150), interpolation=cv2.INTER_AREA)
    pic = (pic // 2 + 90).astype(np.uint8)
    framed = np.zeros((190, 260, 3), np.uint8)
    framed[20:170, 30:230] = pic
    # "auto": the picture less 3 px next to the border
    region = content_region(framed)
    assert region.sum() == (150 - 6) * (200 - 6) and region[23:167, 33:227].all()
    same = np.zeros((150, 200), bool)
    same[3:-3, 3:-3] = True
    ref_sharp = sharpness(pic, mask=same)
    assert sharpness(framed, mask="auto") == pytest.approx(ref_sharp, rel=1e-9)
    assert sharpness(framed, mask=framed.max(axis=2) > 0) > 1.3 * ref_sharp  # outline counted
    assert sharpness(framed) > 1.3 * ref_sharp
    # Canny's hysteresis may link a few edge pixels differently near the cut
    assert edge_density(framed, mask="auto") == pytest.approx(edge_density(pic, mask=same),
                                                              rel=0.01)


def test_ssim_in_strips_equals_the_whole_frame(photo, monkeypatch):
    from steadyframe.metrics import _frames

    a = photo
    b = cv2.GaussianBlur(photo, (0, 0), 1.2)
    mask = np.ones(a.shape[:2], bool)
    mask[:, :40] = False
    whole = (ssim(a, b), ssim(a, b, mask=mask))
    monkeypatch.setattr(_frames, "SSIM_STRIP_PIXELS", 256 * 50)   # strips of 50 rows
    strips = (ssim(a, b), ssim(a, b, mask=mask))
    assert whole[0] < 0.95
    assert strips == pytest.approx(whole, abs=1e-12)


def test_sharpness_in_strips_equals_the_whole_frame(big_photo, monkeypatch):
    from steadyframe.metrics import _frames

    mask = np.ones(big_photo.shape[:2], bool)
    mask[100:180, 50:90] = False
    whole = (sharpness(big_photo), sharpness(big_photo, mask=mask))
    monkeypatch.setattr(_frames, "STRIP_PIXELS", 1000)
    monkeypatch.setattr(_frames, "STRIP_ROWS", 48)   # 320 rows: 7 strips
    strips = (sharpness(big_photo), sharpness(big_photo, mask=mask))
    assert strips == pytest.approx(whole, rel=1e-9)


def test_pixel_differences_in_strips_equal_the_whole_frame(big_photo, monkeypatch):
    from steadyframe.metrics import _frames

    b = cv2.GaussianBlur(big_photo, (0, 0), 1.0)
    mask = np.ones(big_photo.shape[:2], bool)
    mask[:, :100] = False
    whole = (mse(big_photo, b), mse(big_photo, b, mask=mask))
    monkeypatch.setattr(_frames, "STRIP_PIXELS", 1000)
    monkeypatch.setattr(_frames, "STRIP_ROWS", 48)
    assert (mse(big_photo, b), mse(big_photo, b, mask=mask)) == pytest.approx(whole, rel=1e-12)
