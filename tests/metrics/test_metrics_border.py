"""Border-fill masks of third-party outputs: compressed fills found, dark scenery left alone."""

import av
import cv2
import numpy as np
import pytest

from steadyframe.metrics import BorderTracker, border_mask, valid_mask


def _h264_roundtrip(frames, path):
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=30, options={"crf": "28"})
        s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
        for f in frames:
            for p in s.encode(av.VideoFrame.from_ndarray(f, format="bgr24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    with av.open(str(path)) as c:
        return [fr.to_ndarray(format="bgr24") for fr in c.decode(video=0)]


@pytest.fixture(scope="module")
def scene(big_photo):
    return cv2.resize(big_photo, (320, 270), interpolation=cv2.INTER_CUBIC)


def _bordered(scene, k):
    """The scene rotated and shifted with black fill, as a stabilizer leaves it."""
    h, w = 270, 320
    M = cv2.getRotationMatrix2D((w / 2, h / 2), 2.0 + k, 1.0)
    M[:, 2] += (25 + 6 * k, 18 - 5 * k)
    img = cv2.warpAffine(scene, M, (w, h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    truth = cv2.warpAffine(np.full(scene.shape[:2], 255, np.uint8), M, (w, h),
                           flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0) > 0
    return img, truth


def _dark_scene(scene, k):
    """A picture with dark, irregular scenery reaching the bottom-left edge (no fill)."""
    img = scene.copy()
    yy, xx = np.mgrid[0:270, 0:320]
    wobble = 18 * np.sin(xx / 9.0) + 12 * np.cos(yy / 7.0 + k)
    shadow = (xx - 20) ** 2 + (yy - 260) ** 2 < (110 + wobble) ** 2
    img[shadow] = (img[shadow] * 0.04).astype(np.uint8)        # deep shadow, faint texture
    return img, shadow


def test_compressed_black_border_is_found(scene, tmp_path):
    pairs = [_bordered(scene, k) for k in range(4)]
    decoded = _h264_roundtrip([p[0] for p in pairs], tmp_path / "b.mp4")
    tracker = BorderTracker()
    for (_, truth), img in zip(pairs, decoded):
        got = ~tracker.push(img)
        fill = ~truth
        assert fill.mean() > 0.1
        # agreement up to the blended edge pixels
        wrong = (got != fill).mean()
        assert wrong < 0.02, wrong


def test_dark_scenery_touching_the_edge_is_not_border(scene, tmp_path):
    pairs = [_dark_scene(scene, k) for k in range(4)]
    decoded = _h264_roundtrip([p[0] for p in pairs], tmp_path / "d.mp4")
    tracker = BorderTracker()
    for (_, shadow), img in zip(pairs, decoded):
        assert shadow.mean() > 0.1
        assert (1.0 - valid_mask(img).mean()) > 0.05       # the plain dark-pixel rule is fooled
        assert border_mask(img).mean() < 0.005
        assert (~tracker.push(img)).mean() < 0.005


def test_explicit_validity_mask_is_used_as_given(scene):
    img, truth = _bordered(scene, 0)
    assert np.array_equal(BorderTracker().push(img, valid=truth), truth)
