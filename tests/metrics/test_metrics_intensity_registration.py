import math

import cv2
import numpy as np
import pytest

from steadyframe.metrics import (INTENSITY_BOUNDS, corner_error, intensity_segments,
                                 motion_displacements, motion_intensity, register_pair,
                                 registration_stats, rmscd)
from steadyframe.types import InputError


def test_intensity_bounds():
    assert INTENSITY_BOUNDS == (1.0, 3.0)
    assert motion_intensity([0.0, 0.5, 0.999]) == "low"
    assert motion_intensity([0.999]) == "low"
    assert motion_intensity([1.0]) == "medium"
    assert motion_intensity([2.999]) == "medium"
    assert motion_intensity([3.0]) == "high"
    assert motion_intensity([0.5, 5.5]) == "high"  # mean 3.0
    assert motion_intensity(2.0) == "medium"
    # vectors: |(0.6, 0.8)| = 1
    assert motion_intensity([[0.6, 0.8]]) == "medium"
    # failed estimates (NaN) are skipped
    assert motion_intensity([0.2, np.nan]) == "low"


def test_intensity_segments():
    d = [0.1] * 30 + [2.0] * 30 + [7.0] * 5
    assert intensity_segments(d) == ["low", "medium", "high"]
    assert intensity_segments(d, segment=65) == ["medium"]  # mean (3+60+35)/65
    with pytest.raises(InputError):
        intensity_segments([], 30)
    with pytest.raises(InputError):
        intensity_segments([1.0], 0)
    with pytest.raises(InputError):
        motion_intensity([np.nan])


def test_motion_displacements():
    T = np.eye(3)
    T[:2, 2] = (3.0, 4.0)
    d = motion_displacements([np.eye(3), T], (100, 200))
    assert d == pytest.approx([0.0, 5.0])


def test_rmscd_known_values(photo):
    assert rmscd(photo, photo) == 0.0
    a = np.clip(photo, 0, 245)
    b = a + np.uint8(10)
    assert rmscd(a, b) == pytest.approx(10 * math.sqrt(3))  # channel sum, pixel mean
    g = a[:, :, 0]
    assert rmscd(g, g + np.uint8(10)) == pytest.approx(10.0)
    # one channel off by 6 on half of the pixels: sqrt(0.5 * 36)
    c = a.astype(float)
    c[:128, :, 1] += 6
    assert rmscd(a, c) == pytest.approx(math.sqrt(18))
    # warping fill excluded with mask="auto" (on a picture without dark edges)
    bright = (a // 2 + 100).astype(np.uint8)
    d = bright.copy()
    d[:, :20] = 0
    assert rmscd(bright, d, mask="auto") == 0.0 < rmscd(bright, d)
    with pytest.raises(InputError, match="differ in size"):
        rmscd(photo, photo[:10])


def test_registration_stats_values_and_criteria():
    vals = [9.0, 10.0, 11.0, np.nan]  # last attempt failed
    r = registration_stats(vals)
    assert r["attempted"] == 4 and r["succeeded"] == 3
    assert r["mean_rmscd"] == pytest.approx(10.0)
    assert r["variability"] == pytest.approx(np.std([9.0, 10.0, 11.0]))
    assert r["reliability"] == pytest.approx(0.75)
    assert r["criterion"] == "fit succeeded" and r["flags"]

    # without ground truth: registered must not be worse than unregistered
    r = registration_stats(vals, unregistered=[20.0, 5.0, 30.0, 20.0])
    assert r["criterion"] == "rmscd <= unregistered"
    assert r["correct"] == 2 and r["reliability"] == pytest.approx(0.5)
    assert list(r["correct_mask"]) == [True, False, True, False]

    # with ground truth: corner error < 2 px, takes precedence
    r = registration_stats(vals, unregistered=[20.0] * 4, corner_errors=[0.5, 1.99, 2.0, 0.1])
    assert r["criterion"] == "corner_error < 2 px"
    assert r["correct"] == 2  # 2.0 is not < 2; the failed attempt never counts
    assert r["reliability"] == pytest.approx(0.5)

    # explicit failure flags
    r = registration_stats([1.0, 2.0], succeeded=[True, False])
    assert r["succeeded"] == 1 and r["mean_rmscd"] == 1.0 and r["variability"] == 0.0


def test_registration_stats_from_frames(photo):
    shifted = np.roll(photo, 3, axis=1)
    pairs = [(photo, photo, shifted),     # perfect registration
             (photo, shifted, photo),     # registration made it worse
             (photo, None, shifted)]      # failed
    r = registration_stats(iter(pairs))
    assert r["attempted"] == 3 and r["succeeded"] == 2
    assert r["criterion"] == "rmscd <= unregistered"
    assert r["correct"] == 1
    assert r["rmscd"][0] == 0.0 and math.isnan(r["rmscd"][2])


def test_registration_stats_nothing_succeeded():
    r = registration_stats([np.nan, np.nan])
    assert r["mean_rmscd"] is None and r["variability"] is None
    assert r["reliability"] == 0.0
    assert any("no registration succeeded" in f for f in r["flags"])
    with pytest.raises(InputError):
        registration_stats([])
    with pytest.raises(InputError, match="entries"):
        registration_stats([1.0, 2.0], unregistered=[1.0])


def test_corner_error():
    T = np.eye(3)
    T[0, 2] = 1.5
    assert corner_error(T, np.eye(3), (100, 100)) == pytest.approx(1.5)
    assert corner_error(np.eye(3), np.eye(3), (10, 10)) == 0.0


def _shift(img, dx, dy):
    """img moved by (dx, dy) px, black where nothing came in."""
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def test_register_pair_masks_each_alignment_in_its_own_frame(photo):
    ref = photo.copy()
    ref[ref.max(axis=2) <= 8] = 9          # no black in the picture itself
    test = _shift(ref, 100, 0)              # content moved 100 px right, black on the left
    motion = np.array([[1, 0, 100], [0, 1, 0], [0, 0, 1]], float)   # ref p -> test p + 100
    r = register_pair(ref, test, motion, min_overlap=0.1)
    # registered: the 156 columns the frames share, compared in the reference's frame
    assert r["registered"] == pytest.approx(0.0, abs=1e-9)
    assert r["overlap"] == pytest.approx((256 - 100 - 2) / 256, rel=0.01)  # eroded by 2 px
    # mixing the test frame's own mask (its left 100 columns) into the registered
    # comparison would leave 56 - 4 columns, below the 25 % asked for here
    assert math.isfinite(register_pair(ref, test, motion, min_overlap=0.25)["registered"])
    # unregistered: both frames on one grid, their own content masks
    assert r["unregistered"] > 10


def test_register_pair_identity_is_already_registered(photo):
    r = register_pair(photo, photo, np.eye(3))
    assert r["identity"] and r["registered"] == r["unregistered"] == 0.0
    near = np.eye(3)
    near[0, 2] = 0.3
    r = register_pair(photo, photo, near)
    assert not r["identity"] and r["registered"] > 0


def test_already_registered_pairs_count_as_correct():
    # 4 attempts: two real fits (one correct), two steady pairs whose fit gave up
    vals = np.array([2.0, 9.0, np.nan, np.nan])
    unreg = np.array([8.0, 8.0, 1.5, 1.5])
    ok = np.array([True, True, False, False])
    base = registration_stats(vals, succeeded=ok, unregistered=unreg)
    assert base["reliability"] == pytest.approx(0.25)
    steady = registration_stats(vals, succeeded=ok, unregistered=unreg,
                                already_registered=[False, False, True, True])
    assert steady["reliability"] == pytest.approx(0.75)
    assert steady["already_registered"] == 2 and steady["succeeded"] == 4
    assert steady["mean_rmscd"] == pytest.approx(np.mean([2.0, 9.0, 1.5, 1.5]))
    with pytest.raises(InputError, match="already_registered"):
        registration_stats(vals, already_registered=[True])
