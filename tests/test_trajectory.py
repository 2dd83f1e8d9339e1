"""Trajectory accumulation, parameterisation and corrections."""

import numpy as np
import pytest

from steadyframe.motion import compose_similarity
from steadyframe.trajectory import accumulate, corrections, from_params, to_params

SIZE = (640, 360)


def _sim(tx, ty, deg, s=1.0):
    a = np.deg2rad(deg)
    return np.array([[s * np.cos(a), -s * np.sin(a), tx], [s * np.sin(a), s * np.cos(a), ty], [0, 0, 1.0]])


def test_accumulate_composes_in_frame_order():
    m = np.stack([_sim(1, 0, 0), _sim(0, 2, 0), _sim(0, 0, 10)])
    C = accumulate(m)
    assert C.shape == (4, 3, 3)
    np.testing.assert_allclose(C[0], np.eye(3))
    np.testing.assert_allclose(C[3], m[2] @ m[1] @ m[0])


@pytest.mark.parametrize("kind", ["similarity", "affine", "homography"])
def test_params_round_trip(kind):
    rng = np.random.default_rng(1)
    mats = []
    for _ in range(20):
        m = _sim(*rng.normal(0, 20, 2), rng.normal(0, 5), np.exp(rng.normal(0, 0.05)))
        if kind in ("affine", "homography"):
            m[:2, :2] = m[:2, :2] @ np.array([[1.02, 0.03], [-0.01, 0.97]])
        if kind == "homography":
            m[2, :2] = rng.normal(0, 1e-5, 2)
        mats.append(m)
    C = np.stack(mats)
    P = to_params(C, SIZE)
    back = from_params(P, SIZE)
    np.testing.assert_allclose(back / back[:, 2:3, 2:3], C / C[:, 2:3, 2:3], atol=1e-9)
    if kind == "similarity":
        assert np.all(P[:, 4:] == 0)


def test_rotation_about_centre_has_no_translation_parameter():
    w, h = SIZE
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    R = _sim(0, 0, 3.0)
    T = np.eye(3); T[:2, 2] = c
    Ti = np.eye(3); Ti[:2, 2] = -c
    P = to_params((T @ R @ Ti)[None], SIZE)[0]
    assert abs(P[0]) < 1e-9 and abs(P[1]) < 1e-9
    assert P[2] == pytest.approx(np.deg2rad(3.0))


def test_angle_is_unwrapped_over_time():
    C = np.stack([_sim(0, 0, d) for d in np.arange(0, 400, 20)])
    P = to_params(C, SIZE)
    assert np.all(np.diff(P[:, 2]) > 0)
    assert P[-1, 2] == pytest.approx(np.deg2rad(380))


def test_corrections_map_input_onto_smoothed_path():
    C = np.stack([_sim(5, -3, 1), _sim(2, 2, 0)])
    S = np.stack([np.eye(3), np.eye(3)])
    W = corrections(C, S)
    np.testing.assert_allclose(W @ C, S, atol=1e-12)


def test_compose_similarity_agrees():
    np.testing.assert_allclose(compose_similarity(3, 4, np.deg2rad(10), 1.1), _sim(3, 4, 10, 1.1), atol=1e-12)


def test_clamp_corrections_scales_wild_corrections_back():
    from steadyframe.trajectory import clamp_corrections

    ok = _sim(10, -5, 1.0)
    wild = _sim(400, 300, 40.0, 2.0)
    out, clamped = clamp_corrections(np.stack([ok, wild]), SIZE)
    assert clamped.tolist() == [False, True]
    np.testing.assert_allclose(out[0], ok)
    P = to_params(out[1:], SIZE)[0]
    assert np.hypot(P[0], P[1]) <= 0.25 * np.hypot(*SIZE) + 1e-6
    assert abs(np.rad2deg(P[2])) <= 15 + 1e-6 and abs(P[3]) <= np.log(1.25) + 1e-9
