import math

import numpy as np
import pytest

import steadyframe.motion as motion
from steadyframe.motion import compose_similarity, decompose


def test_all_exports_exist():
    expect = {"MODELS", "ESTIMATORS", "fit_motion", "reject_moving", "align_direct", "ransac",
              "Translation", "Rigid", "Similarity", "Affine", "Homography", "decompose",
              "compose_similarity"}
    assert expect <= set(motion.__all__)
    for name in motion.__all__:
        assert hasattr(motion, name)


def test_compose_decompose_roundtrip():
    M = compose_similarity(3.0, -4.0, math.radians(12.5), 1.2)
    d = decompose(M)
    assert d == pytest.approx({"tx": 3.0, "ty": -4.0, "angle_deg": 12.5, "scale": 1.2})
    np.testing.assert_allclose(M[:2, :2] / 1.2 @ (M[:2, :2] / 1.2).T, np.eye(2), atol=1e-12)
    assert decompose(np.eye(3)) == pytest.approx({"tx": 0, "ty": 0, "angle_deg": 0, "scale": 1})
    assert decompose(2 * M) == pytest.approx(d)  # homogeneous scale ignored
