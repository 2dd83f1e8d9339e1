import doctest

import numpy as np
import pytest
from scipy.spatial.distance import cdist

import steadyframe.keypoints as K
from steadyframe.keypoints import anms, cell_index, remove_border, spread_grid, top_k


def test_doctests():
    res = doctest.testmod(K)
    assert res.attempted > 0 and res.failed == 0


def test_top_k_order_and_bounds():
    s = np.array([3.0, 1.0, 2.0, 3.0])
    assert top_k(s, 2).tolist() == [0, 3]
    assert top_k(s, 10).tolist() == [0, 3, 2, 1]
    assert top_k(s, 0).size == 0
    assert top_k(s, None).size == 4


def test_remove_border_edges_and_nan():
    xy = np.array([[2, 2], [1.9, 5], [7, 7], [7.1, 7], [np.nan, 5]], np.float32)
    assert remove_border(xy, (10, 10), 2).tolist() == [True, False, True, False, False]
    assert remove_border(np.zeros((0, 2)), (10, 10), 2).shape == (0,)


def test_spread_grid_round_robin():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 100, (1000, 2))
    s = rng.random(1000)
    idx = spread_grid(xy, s, (100, 100), (4, 4), 64)
    assert len(idx) == 64 and len(set(idx.tolist())) == 64
    counts = np.bincount(cell_index(xy[idx], (100, 100), (4, 4)), minlength=16)
    assert counts.tolist() == [4] * 16            # perfectly even when every cell has enough
    # each cell's picks are that cell's best points
    cells = cell_index(xy, (100, 100), (4, 4))
    for c in range(16):
        best = np.sort(s[cells == c])[::-1][:4]
        assert np.allclose(np.sort(s[idx][cells[idx] == c])[::-1], best)
    # k larger than available returns everything once
    assert sorted(spread_grid(xy[:10], s[:10], (100, 100), (4, 4), 50).tolist()) == list(range(10))
    assert spread_grid(np.zeros((0, 2)), np.zeros(0), (100, 100), (4, 4), 5).size == 0


@pytest.mark.parametrize("robust", [0.9, 1.0])
def test_anms_matches_brute_force(robust):
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 200, (700, 2))
    s = rng.exponential(1.0, 700)
    radius = K._suppression_radius(xy, s, robust)
    d = cdist(xy, xy)
    r_rob = np.where(s[:, None] < robust * s[None, :], d, np.inf).min(1)
    r_any = np.where(s[:, None] < s[None, :], d, np.inf).min(1)
    assert np.allclose(radius, np.where(np.isfinite(r_rob), r_rob, r_any))
    idx = anms(xy, s, 50, robust=robust)
    assert idx[0] == np.argmax(s) and len(idx) == 50
    assert np.all(np.diff(radius[idx]) <= 0)


def test_anms_small_inputs():
    assert anms(np.zeros((0, 2)), np.zeros(0), 5).size == 0
    assert anms(np.array([[1.0, 2.0]]), np.array([1.0]), 5).tolist() == [0]
    assert anms(np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([1.0, 1.0]), 1).tolist() == [0]
