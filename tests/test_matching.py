import numpy as np
import pytest

from steadyframe.matching import match
from steadyframe.types import Features, OptionError


def _binary(n, seed):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (n, 32), dtype=np.uint8)


def _flip_bits(d, nbits, seed):
    rng = np.random.default_rng(seed)
    bits = np.unpackbits(d, axis=1)
    for row in bits:
        row[rng.choice(bits.shape[1], nbits, replace=False)] ^= 1
    return np.packbits(bits, axis=1)


def _feat(desc, binary=True):
    n = len(desc)
    xy = np.stack([np.arange(n), np.zeros(n)], 1).astype(np.float32)
    return Features(xy, np.ones(n, np.float32), desc, binary)


@pytest.mark.parametrize("method", ["bf", "flann"])
def test_binary_identity_permutation(method):
    d = _binary(200, 0)
    perm = np.random.default_rng(1).permutation(200)
    ia, ib, dist = match(_feat(d), _feat(_flip_bits(d[perm], 8, 2)), method=method, ratio=0.8)
    assert ia.dtype.kind == "i" and ib.dtype.kind == "i" and dist.dtype == np.float32
    assert len(ia) >= 190                                # LSH is approximate
    assert np.all(perm[ib] == ia)
    assert np.allclose(dist, 8) and np.all(np.diff(dist) >= 0)


@pytest.mark.parametrize("method", ["bf", "flann"])
def test_float_l2(method):
    rng = np.random.default_rng(5)
    d = rng.normal(size=(150, 128)).astype(np.float32)
    noisy = d + rng.normal(scale=0.05, size=d.shape).astype(np.float32)
    ia, ib, dist = match(_feat(d, False), _feat(noisy, False), method=method, ratio=0.8)
    assert len(ia) >= 145 and np.all(ia == ib)
    assert np.allclose(dist, np.linalg.norm(d[ia] - noisy[ib], axis=1), rtol=1e-4)


def test_ratio_rejects_ambiguous():
    a = _binary(20, 7)
    # b holds every a twice, each with 2 different flipped bits: ambiguous
    b = np.vstack([_flip_bits(a, 2, 8), _flip_bits(a, 2, 9)])
    assert len(match(_feat(a), _feat(b), ratio=0.8)[0]) == 0
    ia, ib, dist = match(_feat(a), _feat(b), ratio=0)    # ratio 0 disables the test
    assert len(ia) == 20 and np.all(ib % 20 == ia) and np.all(dist == 2)


def test_mutual_and_top_n():
    a = _binary(30, 10)
    b = np.vstack([a[:10], _flip_bits(a[:1], 1, 11)])   # many a rows match b poorly
    ia, ib, _ = match(_feat(a), _feat(b), ratio=0)
    assert len(ia) == 30                                 # every query gets its nearest
    ia_m, ib_m, d_m = match(_feat(a), _feat(b), ratio=0, mutual=True)
    assert sorted(ia_m.tolist()) == list(range(10)) and np.all(ib_m == ia_m) and np.all(d_m == 0)
    ia_t, _, d_t = match(_feat(a), _feat(b), ratio=0, top_n=5)
    assert len(ia_t) == 5 and np.all(d_t == 0)


def test_empty_and_errors():
    e = Features.empty(32, True)
    full = _feat(_binary(5, 12))
    for x, y in ((e, full), (full, e), (e, e)):
        ia, ib, dist = match(x, y)
        assert ia.shape == ib.shape == dist.shape == (0,)
        assert dist.dtype == np.float32
    one = _feat(_binary(1, 13))
    assert len(match(one, one, method="flann")[0]) == 1
    with pytest.raises(OptionError, match="bf, flann"):
        match(full, full, method="knn")


def test_matches_record_no_fallback_when_none_taken():
    d = _binary(50, 14)
    for method in ("bf", "flann"):
        m = match(_feat(d), _feat(d), method=method, ratio=0.8, mutual=True)
        ia, ib, dist = m                                  # still unpacks as a triple
        assert m.fallback == "" and m.ia is ia and m.ib is ib and m.dist is dist


def test_flann_failure_falls_back_to_brute_force_and_says_so(monkeypatch, caplog):
    import cv2

    import steadyframe.matching as matching

    real = matching._matcher

    class Broken:
        def knnMatch(self, *args, **kwargs):
            raise cv2.error("index build failed")

    monkeypatch.setattr(matching, "_matcher", lambda method, binary: Broken() if method == "flann"
                        else real(method, binary))
    monkeypatch.setattr(matching, "_logged", set())
    d = _binary(80, 15)
    b = _flip_bits(d, 4, 16)
    exact = match(_feat(d), _feat(b), method="bf", ratio=0.8, mutual=True)
    with caplog.at_level("WARNING", logger="steadyframe.matching"):
        first = match(_feat(d), _feat(b), method="flann", ratio=0.8, mutual=True)
        second = match(_feat(d), _feat(b), method="flann", ratio=0.8, mutual=True)
    for got in (first, second):
        assert got.fallback.startswith("FLANN failed (") and "brute force used" in got.fallback
        for x, y in zip(got, exact):
            np.testing.assert_array_equal(x, y)
    assert sum("FLANN failed" in r.getMessage() for r in caplog.records) == 1  # logged once


def test_tiny_lsh_index_is_recorded():
    one = _feat(_binary(1, 17))
    m = match(one, one, method="flann")
    assert len(m[0]) == 1 and "brute force used" in m.fallback
