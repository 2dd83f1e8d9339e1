"""Display-rotation flags are honoured: frames come out upright."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from _iosynth import asymmetric_image, make_clip
from steadyframe.io import open_source, probe, read_frames
from steadyframe.io._frame import normalize_rotation, rotate_upright


@pytest.mark.parametrize("flag,expected_rotation,cv_code", [
    (-90, 270, cv2.ROTATE_90_CLOCKWISE),       # phone held upright
    (90, 90, cv2.ROTATE_90_COUNTERCLOCKWISE),
    (180, 180, cv2.ROTATE_180),
])
def test_rotation_flag_applied(tmp_path, flag, expected_rotation, cv_code):
    coded = asymmetric_image(96, 64)
    p = make_clip(tmp_path / f"rot{flag}.mkv", [coded] * 3, codec="ffv1", pix_fmt="bgr0", rotation=flag)
    with open_source(p) as src:
        assert src.rotation == expected_rotation
        frames = list(src)
        if expected_rotation in (90, 270):
            assert (src.width, src.height) == (64, 96)
        else:
            assert (src.width, src.height) == (96, 64)
    expected = cv2.rotate(coded, cv_code)
    for f in frames:
        assert f.image.flags.c_contiguous
        np.testing.assert_array_equal(f.image, expected)


def test_rotation_matches_opencv_autorotate(tmp_path):
    """An independent decoder (OpenCV's, which applies the flag) agrees."""
    coded = asymmetric_image(96, 64)
    p = make_clip(tmp_path / "rot.mp4", [coded] * 3, codec="libx264", pix_fmt="yuv444p",
                  rotation=-90, options={"crf": "0"})
    ours = read_frames(p, max_frames=1)[0]
    cap = cv2.VideoCapture(str(p))
    ok, theirs = cap.read()
    cap.release()
    if not ok or theirs.shape != ours.shape:
        pytest.skip("this OpenCV build does not auto-rotate")
    assert np.abs(ours.astype(int) - theirs.astype(int)).mean() < 3


def test_probe_reports_rotated_size(tmp_path):
    p = make_clip(tmp_path / "r.mp4", [asymmetric_image(96, 64)] * 2, rotation=-90)
    info = probe(p)
    assert (info.width, info.height, info.rotation) == (64, 96, 270)


def test_normalize_rotation_unit():
    assert [normalize_rotation(a) for a in (0, None, 90, -90, 180, -180, 270, 89.6, 360)] == \
        [0, 0, 90, 270, 180, 180, 270, 90, 0]


def test_rotate_upright_unit():
    img = np.arange(6, dtype=np.uint8).reshape(2, 3, 1).repeat(3, axis=2)
    assert rotate_upright(img, 0) is not None
    np.testing.assert_array_equal(rotate_upright(img, 90), np.rot90(img, 1))
    np.testing.assert_array_equal(rotate_upright(img, 180), np.rot90(img, 2))
    np.testing.assert_array_equal(rotate_upright(img, 270), np.rot90(img, -1))
    strided = img[:, ::2]
    assert rotate_upright(strided, 0).flags.c_contiguous
