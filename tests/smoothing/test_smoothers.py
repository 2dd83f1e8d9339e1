"""Camera-path smoothers: jitter removal, pans, causality, streaming, l1."""

from __future__ import annotations

import numpy as np
import pytest

from steadyframe.config import SmoothConfig
from steadyframe.smoothing import SMOOTHERS, L1BandSmoother, L1Smoother, Smoother, make_smoother
from steadyframe.types import OptionError

N = 600
R = 15
ONLINE = ["average", "gaussian", "kalman", "kalman-median", "lock", "median", "none"]
FIR = ["average", "gaussian", "median"]


def trend(n=N):
    t = np.arange(n, dtype=float)
    return np.stack([2.0 * t + 20 * np.sin(2 * np.pi * t / 300),
                     -1.0 * t + 10 * np.sin(2 * np.pi * t / 200 + 1.0)], axis=1)


def jitter(kind, n=N, seed=0):
    t = np.arange(n, dtype=float)
    if kind == "white":
        return np.random.default_rng(seed).normal(0.0, 3.0, (n, 2))
    # 8 Hz vibration at 30 fps, amplitude 3 px
    return np.stack([3 * np.sin(2 * np.pi * 8 / 30 * t), 3 * np.cos(2 * np.pi * 8 / 30 * t)], axis=1)


def reduction(name, kind, radius=R):
    tr = trend()
    raw = tr + jitter(kind)
    sm = SMOOTHERS.get(name)(radius=radius).smooth(raw)
    inner = slice(2 * radius, N - 2 * radius)
    rms = lambda a: np.sqrt(np.mean((a[inner] - tr[inner]) ** 2))  # noqa: E731
    return rms(raw) / rms(sm)


def test_registry_and_factory():
    assert SMOOTHERS.names() == sorted(ONLINE + ["l1", "l1-band"])
    sm = make_smoother(SmoothConfig(method="kalman", radius=7, lookahead=0))
    assert sm.name == "kalman" and sm.radius == 7
    with pytest.raises(OptionError):
        make_smoother(SmoothConfig(method="wobble"))
    with pytest.raises(OptionError, match="offline only"):
        make_smoother(SmoothConfig(method="l1-band", lookahead=5))
    assert isinstance(make_smoother(SmoothConfig(method="l1-band")), L1BandSmoother)
    assert isinstance(make_smoother(SmoothConfig(method="l1", lookahead=5)), L1Smoother)  # model-predictive
    with pytest.raises(OptionError):
        SMOOTHERS.get("gaussian")(radius=-1)


def test_settings_are_frozen():
    sm = SMOOTHERS.get("gaussian")(radius=5)
    with pytest.raises(Exception):
        sm.radius = 9  # type: ignore[misc]


def test_lag_and_offline_flags():
    for name in FIR:
        assert SMOOTHERS.get(name)(radius=R).lag == R
    assert SMOOTHERS.get("kalman")(radius=R).lag is None
    assert SMOOTHERS.get("l1-band")(radius=R).requires_offline
    assert not any(SMOOTHERS.get(n)(radius=R).requires_offline for n in ONLINE)


# Residual RMS against the trend, raw / smoothed, frames 30..569, radius 15.
# Reached (seeded data): white sigma=3:  average 5.2, gaussian 4.8, kalman 5.0,
# kalman-median 5.0, median 2.0, l1 4.4 (straight segments cut the sinusoid,
# see test_l1_*);  8 Hz sine:  average 7.7,
# gaussian 14, kalman 140, kalman-median 140, median 2.7, l1 14.
@pytest.mark.parametrize("name,kind,factor", [
    ("average", "white", 4.0), ("gaussian", "white", 4.0), ("kalman", "white", 4.0),
    ("kalman-median", "white", 4.0), ("median", "white", 1.7), ("l1-band", "white", 3.0),
    ("average", "sine", 6.0), ("gaussian", "sine", 10.0), ("kalman", "sine", 50.0),
    ("kalman-median", "sine", 50.0), ("median", "sine", 2.3), ("l1-band", "sine", 8.0),
])
def test_jitter_reduction(name, kind, factor):
    assert reduction(name, kind) >= factor


def test_larger_radius_is_smoother():
    for name in ["gaussian", "average", "kalman", "median"]:
        assert reduction(name, "white", radius=25) > reduction(name, "white", radius=5)


def test_causal_kalman_still_reduces_jitter():
    # forward filter only (lookahead 0): white 2.5x; lookahead 5: 3.6x
    tr = trend()
    raw = tr + jitter("white")
    sm = SMOOTHERS.get("kalman")(radius=R)
    inner = slice(2 * R, N - 2 * R)
    rms = lambda a: np.sqrt(np.mean((a[inner] - tr[inner]) ** 2))  # noqa: E731
    assert rms(raw) / rms(sm.causal(raw, 0)) >= 2.0
    assert rms(raw) / rms(sm.causal(raw, 5)) >= 3.0


def test_linear_pan_kept():
    t = np.arange(300, dtype=float)
    pan = np.stack([3.0 * t - 7, -0.5 * t + 2, 0.001 * t, np.zeros_like(t)], axis=1)
    inside = slice(R, 300 - R)
    for name in FIR:
        out = SMOOTHERS.get(name)(radius=R).smooth(pan)
        np.testing.assert_allclose(out[inside], pan[inside], atol=1e-9, err_msg=name)
    # a pan is the constant-velocity model's own motion: kept to 1e-5 px
    # everywhere (measured 5e-6), ends included
    out = SMOOTHERS.get("kalman")(radius=R).smooth(pan)
    np.testing.assert_allclose(out, pan, atol=1e-4)
    # kalman-median: exact inside; the clipped median windows drag the ends
    out = SMOOTHERS.get("kalman-median")(radius=R).smooth(pan)
    np.testing.assert_allclose(out[inside], pan[inside], atol=1e-4)
    # the forward filter (lookahead 0) follows a pan without lag once settled
    out = SMOOTHERS.get("kalman")(radius=R).causal(pan, 0)
    np.testing.assert_allclose(out[60:], pan[60:], atol=1e-3)


def test_ends_have_no_padding_drag():
    # constant path with jitter-free ends: renormalised kernels keep it constant
    path = np.full((50, 2), 7.0)
    for name in ONLINE + ["l1-band"]:
        np.testing.assert_allclose(SMOOTHERS.get(name)(radius=R).smooth(path), path, atol=1e-9)


def test_lock_and_none():
    raw = trend() + jitter("white")
    lock = SMOOTHERS.get("lock")(radius=R)
    np.testing.assert_array_equal(lock.smooth(raw), np.repeat(raw[:1], N, axis=0))
    np.testing.assert_array_equal(lock.causal(raw, 0), np.repeat(raw[:1], N, axis=0))
    np.testing.assert_array_equal(SMOOTHERS.get("lock")(radius=0).smooth(raw), np.repeat(raw[:1], N, axis=0))
    none = SMOOTHERS.get("none")(radius=R)
    np.testing.assert_array_equal(none.smooth(raw), raw)
    np.testing.assert_array_equal(none.causal(raw, 3), raw)


@pytest.mark.parametrize("name", [n for n in ONLINE + ["l1-band"] if n != "lock"])
def test_radius_zero_is_identity(name):
    raw = trend(100) + jitter("white", 100)
    sm = SMOOTHERS.get(name)(radius=0)
    np.testing.assert_array_equal(sm.smooth(raw), raw)
    if not sm.requires_offline:
        np.testing.assert_array_equal(sm.causal(raw, 2), raw)


def test_one_dimensional_path():
    raw = trend(80)[:, 0] + jitter("white", 80)[:, 0]
    sm = SMOOTHERS.get("gaussian")(radius=5)
    out = sm.smooth(raw)
    assert out.shape == raw.shape
    np.testing.assert_allclose(out, sm.smooth(raw[:, None])[:, 0])
    assert sm.causal(raw, 2).shape == raw.shape


def test_bad_input():
    sm = SMOOTHERS.get("gaussian")(radius=3)
    with pytest.raises(ValueError):
        sm.smooth(np.array([[0.0, np.nan]]))
    with pytest.raises(OptionError):
        sm.causal(np.zeros((5, 2)), -1)
    assert sm.smooth(np.zeros((0, 4))).shape == (0, 4)
    assert sm.causal(np.zeros((0, 4)), 3).shape == (0, 4)


@pytest.mark.parametrize("name", ONLINE)
@pytest.mark.parametrize("lookahead", [0, 3, 20])
def test_causal_uses_only_allowed_future(name, lookahead):
    raw = trend(120) + jitter("white", 120)
    sm = SMOOTHERS.get(name)(radius=6)
    base = sm.causal(raw, lookahead)
    rng = np.random.default_rng(5)
    for t in (0, 10, 50, 100):
        pert = raw.copy()
        pert[t + lookahead + 1:] += rng.normal(0, 50, pert[t + lookahead + 1:].shape)
        out = sm.causal(pert, lookahead)
        np.testing.assert_array_equal(out[:t + 1], base[:t + 1], err_msg=f"{name} t={t}")
        if name in ("average", "gaussian", "kalman") and t + lookahead + 1 < 120 and lookahead < 20:
            # and the lookahead is really used: frame t + lookahead changes out[t]
            pert2 = raw.copy()
            pert2[t + lookahead] += 40.0
            assert not np.array_equal(sm.causal(pert2, lookahead)[t], base[t])


@pytest.mark.parametrize("name", ONLINE)
@pytest.mark.parametrize("lookahead", [0, 1, 4, 30])
@pytest.mark.parametrize("n", [1, 5, 97])
def test_stream_equals_causal(name, lookahead, n):
    raw = trend(n) + jitter("white", n)
    sm = SMOOTHERS.get(name)(radius=8)
    st = sm.stream(lookahead)
    got = {}
    for i, row in enumerate(raw):
        outs = st.push(row)
        # output t comes out exactly when sample t + lookahead is pushed
        assert [j for j, _ in outs] == ([i - lookahead] if i >= lookahead else [])
        got.update(outs)
    tail = st.flush()
    assert [j for j, _ in tail] == list(range(max(0, n - lookahead), n))
    got.update(tail)
    assert sorted(got) == list(range(n))
    streamed = np.array([got[i] for i in range(n)])
    np.testing.assert_array_equal(streamed, sm.causal(raw, lookahead))
    with pytest.raises(RuntimeError):
        st.push(raw[0])


@pytest.mark.parametrize("name", ["average", "gaussian", "median", "kalman", "kalman-median"])
def test_stream_memory_is_bounded(name):
    sm = SMOOTHERS.get(name)(radius=5)
    st = sm.stream(3)
    for i in range(2000):
        st.push(np.array([float(i), -float(i)]))
    bufs = [st._buf] if hasattr(st, "_buf") else [st._a._buf, st._b._buf]
    assert all(len(b) <= 5 + 3 + 1 for b in bufs)


@pytest.mark.parametrize("name", ["average", "gaussian", "median", "kalman", "kalman-median"])
def test_long_lookahead_matches_offline(name):
    raw = trend(150) + jitter("white", 150)
    sm = SMOOTHERS.get(name)(radius=10)
    np.testing.assert_allclose(sm.causal(raw, 150), sm.smooth(raw), atol=1e-7)
    assert sm.causal(raw, None) is not None
    np.testing.assert_array_equal(sm.causal(raw, None), sm.smooth(raw))


def test_fir_exact_at_lag():
    raw = trend(150) + jitter("white", 150)
    for name in FIR:
        sm = SMOOTHERS.get(name)(radius=10)
        np.testing.assert_allclose(sm.causal(raw, sm.lag), sm.smooth(raw), atol=1e-9)


def test_median_removes_spike():
    path = np.zeros((60, 1))
    path[30] = 100.0
    out = SMOOTHERS.get("median")(radius=3).smooth(path)
    np.testing.assert_array_equal(out, np.zeros((60, 1)))


# --- l1 -----------------------------------------------------------------------

def _l1_case(n=N, seed=0):
    raw = trend(n) + jitter("white", n, seed)
    sm = SMOOTHERS.get("l1-band")(radius=R)
    return raw, sm, sm.smooth(raw)


def test_l1_within_bound_and_piecewise_linear():
    raw, sm, out = _l1_case()
    b = sm.bounds(raw)
    assert np.all(b > 0)
    assert np.all(np.abs(out - raw) <= b + 1e-9)
    d2 = np.abs(np.diff(out, 2, axis=0))
    # piecewise constant / linear / parabolic: the third difference vanishes on
    # most frames (measured 97 %)
    assert np.mean(np.abs(np.diff(out, 3, axis=0)) < 1e-6 * b) > 0.9
    # and it is much smoother than the raw path (sum |D2|: raw ~ 5400, l1 ~ 25)
    assert d2.sum() < 0.05 * np.abs(np.diff(raw, 2, axis=0)).sum()
    # smoother than the Gaussian of the same radius in the L1 sense
    g = SMOOTHERS.get("gaussian")(radius=R).smooth(raw)
    assert d2.sum() < np.abs(np.diff(g, 2, axis=0)).sum()


def test_l1_chunks_match_one_program():
    from steadyframe.smoothing.l1_band import l1_path
    raw = trend(700) + jitter("white", 700, seed=3)
    b = float(SMOOTHERS.get("l1-band")(radius=R).bounds(raw)[0])
    w = (10.0, 1.0, 100.0)
    obj = lambda x: sum(wk * np.abs(np.diff(x, k + 1)).sum() for k, wk in enumerate(w))  # noqa: E731
    chunked = l1_path(raw[:, 0], b, chunk=150, overlap=50)
    whole = l1_path(raw[:, 0], b, chunk=1000, overlap=50)
    assert np.all(np.abs(chunked - raw[:, 0]) <= b + 1e-9)
    assert obj(chunked) <= 1.01 * obj(whole)


def test_l1_is_offline_only():
    raw = trend(60)
    sm = SMOOTHERS.get("l1-band")(radius=5)
    with pytest.raises(OptionError, match="l1-band smoother is offline only"):
        sm.causal(raw, 10)
    with pytest.raises(OptionError, match="l1-band smoother is offline only"):
        sm.stream(0)
    np.testing.assert_array_equal(sm.causal(raw, None), sm.smooth(raw))


def test_l1_keeps_linear_pan():
    t = np.arange(200, dtype=float)
    pan = np.stack([2.0 * t, -t], axis=1) + jitter("white", 200)
    sm = SMOOTHERS.get("l1-band")(radius=R)
    out = sm.smooth(pan)
    line = np.stack([2.0 * t, -t], axis=1)
    assert np.all(np.abs(out - pan) <= sm.bounds(pan) + 1e-9)
    # the tie-breaking fidelity term centres the path on the pan (measured 4x)
    inner = slice(R, 200 - R)
    assert np.sqrt(np.mean((out[inner] - line[inner]) ** 2)) < 0.5 * 3.0


def test_base_class_is_abstract():
    with pytest.raises(NotImplementedError):
        Smoother(radius=3).smooth(np.zeros((5, 1)) + np.arange(5)[:, None])
