"""LiveStabilizer: the API for robot software (frames + timestamps in, frames + transforms out)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from steadyframe.live import LiveFrame, LiveStabilizer
from steadyframe.types import OptionError

from live_helpers import shaky


def test_outputs_carry_image_transform_timestamp_and_latency():
    _, frames, _ = shaky(40)
    st = LiveStabilizer(latency_frames=3)
    out = []
    for i, f in enumerate(frames):
        got = st.push(f, i / 30.0)
        assert len(got) == (1 if i >= 3 else 0)
        out += got
    out += st.flush()
    assert [o.index for o in out] == list(range(40))
    o = out[10]
    assert isinstance(o, LiveFrame)
    assert o.image.shape == frames[10].shape and o.image.dtype == np.uint8
    assert o.transform.shape == (3, 3) and np.isfinite(o.transform).all()
    assert o.timestamp == pytest.approx(10 / 30.0)
    assert o.latency >= 0 and o.latency_frames == 3
    s = st.stats()
    assert s["frames_in"] == s["frames_out"] == 40
    assert s["motion_intensity"] == "high" and s["inliers"] > 20 and s["latency_frames"] == 3


def test_process_returns_newest_or_none_and_zero_lookahead_is_immediate():
    _, frames, _ = shaky(40)
    st = LiveStabilizer(latency_frames=0)
    for i, f in enumerate(frames[:5]):
        o = st.process(f, float(i))
        assert o is not None and o.index == i and o.latency_frames == 0


def test_no_shared_state_between_instances():
    _, frames, _ = shaky(40)
    a, b = LiveStabilizer(), LiveStabilizer()
    outs_a = [o for f in frames[:20] for o in a.push(f)]
    outs_b = []
    for f in frames[:20]:
        outs_b += b.push(f)
        a.reconfigure(channel="orb")  # changing one instance never touches the other
    assert b.channel == "klt"
    first = [o for f in frames[:20] for o in LiveStabilizer().push(f)]
    for x, y in zip(first, outs_b):
        np.testing.assert_allclose(x.transform, y.transform)
    assert len(outs_a) == 17


def test_reconfigure_between_frames_keeps_every_frame():
    _, frames, _ = shaky(40)
    st = LiveStabilizer(latency_frames=2)
    out = []
    for i, f in enumerate(frames):
        out += st.push(f)
        if i == 15:
            st.reconfigure(channel="orb", strength=4)
    out += st.flush()
    assert len(out) == 40  # buffered frames were finished with the old settings
    assert st.channel == "orb" and st.strength == 4 and st.stats()["rebuilds"] == 1
    with pytest.raises(OptionError):
        st.reconfigure(channel="nope")
    assert st.channel == "orb"


def test_thread_safe_push_stats_reconfigure():
    _, frames, _ = shaky(60)
    st = LiveStabilizer(latency_frames=2)
    errors, outs = [], []
    stop = threading.Event()

    def feed():
        try:
            for f in frames:
                outs.extend(st.push(f))
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)
        finally:
            stop.set()

    def poke():
        k = 0
        while not stop.is_set():
            try:
                st.stats()
                if k % 20 == 0:
                    st.reconfigure(strength=5 + k % 7)
            except Exception as e:  # pragma: no cover
                errors.append(e)
            k += 1

    threads = [threading.Thread(target=feed), threading.Thread(target=poke), threading.Thread(target=poke)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not errors
    outs += st.flush()
    assert len(outs) == 60


def test_frame_size_change_starts_a_new_stream_and_bad_frames_raise():
    _, frames, _ = shaky(40)
    st = LiveStabilizer(latency_frames=1)
    out = [o for f in frames[:5] for o in st.push(f)]
    small = [f[::2, ::2].copy() for f in frames[5:10]]
    for f in small:
        out += st.push(f)
    out += st.flush()
    assert len(out) == 10 and out[-1].image.shape == small[0].shape
    with pytest.raises(OptionError):
        st.push(np.zeros((10, 10), np.uint8))
    with pytest.raises(OptionError):
        LiveStabilizer(latency_frames=-1)


@pytest.mark.parametrize("opts", [dict(smoother="l1"), dict(border="fill"), dict(smoother="l1", border="crop")])
def test_live_runs_the_crop_constrained_path_and_fill_within_its_lookahead(opts):
    from steadyframe.warp import required_zoom

    _, frames, _ = shaky(30)
    st = LiveStabilizer(latency_frames=4, **opts)
    out = [o for i, f in enumerate(frames) for o in st.push(f, i / 30.0)] + st.flush()
    assert [o.index for o in out] == list(range(30))
    assert all(o.latency_frames <= 4 for o in out)
    h, w = frames[0].shape[:2]
    if opts.get("border") != "fill":  # the crop window stays inside every frame
        assert np.all(required_zoom(np.stack([o.transform for o in out]), (w, h)) <= 1 + 1e-6)
    else:  # no more black than the picture itself has
        dark = [(o.image.astype(int).sum(axis=2) < 10).mean() - (f.astype(int).sum(axis=2) < 10).mean()
                for o, f in zip(out, frames)]
        assert max(dark) < 0.01, max(dark)
