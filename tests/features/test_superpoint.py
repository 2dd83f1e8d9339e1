"""The superpoint channel: contracts and accuracy on the shipped ONNX model (no
PyTorch needed), the optional runtimes, the MagicLeap weight layout, and, where
PyTorch is installed, that the ONNX model and the PyTorch weights agree."""

import builtins
import importlib.util
import subprocess
import sys

import cv2
import numpy as np
import pytest

from steadyframe.config import ChannelConfig
from steadyframe.features import CHANNELS, make_channel
from steadyframe.features.superpoint import DEFAULT_WEIGHTS, ONNX_WEIGHTS, SuperPointChannel
from steadyframe.features.superpoint._channel import INSTALL_HINT
from steadyframe.features.superpoint._runtime import ONNX_HINT
from steadyframe.types import Correspondences, OptionError

W, H = 160, 120


def _photo(w=W, h=H, name="camera"):
    from steadyframe.bench.photos import load_photo

    g = cv2.cvtColor(load_photo(name), cv2.COLOR_BGR2GRAY)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_AREA)


def _random_channel(**kw):
    """A channel on a random network (PyTorch runtime unless ``deep_runtime`` says otherwise)."""
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import SuperPointNet

    torch.manual_seed(0)
    kw.setdefault("deep_threshold", 1e-4)
    kw.setdefault("deep_runtime", "torch")
    return SuperPointChannel(ChannelConfig(name="superpoint", **kw), net=SuperPointNet(), device="cpu")


def _channel(**kw):
    """A channel on the shipped ONNX model (onnxruntime, no PyTorch), low threshold."""
    pytest.importorskip("onnxruntime")
    kw.setdefault("deep_threshold", 1e-4)
    return SuperPointChannel(ChannelConfig(name="superpoint", **kw))


# --------------------------------------------------------------------------- no torch


def test_registered_and_importable():
    assert "superpoint" in CHANNELS.names()


def _block(monkeypatch, *modules):
    """Make ``import m`` fail for each of ``modules`` (and their submodules)."""
    real = builtins.__import__

    def fake(name, *a, **k):
        if any(name == m or name.startswith(m + ".") for m in modules):
            raise ImportError(f"No module named {name!r}")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    for m in modules:
        monkeypatch.delitem(sys.modules, m, raising=False)


def test_no_torch_runs_the_shipped_model_and_says_when_torch_is_needed(monkeypatch, tmp_path):
    pytest.importorskip("onnxruntime")
    _block(monkeypatch, "torch")
    ch = make_channel(ChannelConfig(name="superpoint"))
    assert ch.net is None and ch.device == "cpu"
    g = _photo()
    assert len(ch.pair(g, np.roll(g, 2, axis=1))) > 20
    with pytest.raises(OptionError) as e:
        make_channel(ChannelConfig(name="superpoint", deep_runtime="torch"))
    msg = str(e.value)
    assert msg == INSTALL_HINT.format("the superpoint channel's PyTorch runtime (deep_runtime='torch')")
    assert "pip install 'steadyframe[deep]'" in msg and "\n" not in msg
    # custom PyTorch weights on the ONNX runtime need torch to convert them
    pt = tmp_path / "mine.pt"
    pt.write_bytes(DEFAULT_WEIGHTS.read_bytes())
    with pytest.raises(OptionError) as e:
        make_channel(ChannelConfig(name="superpoint", weights=str(pt)))
    msg = str(e.value)
    assert "pip install 'steadyframe[deep]'" in msg and "export_onnx" in msg and "\n" not in msg


def test_no_onnxruntime_says_how_to_install(monkeypatch):
    _block(monkeypatch, "onnxruntime")
    with pytest.raises(OptionError) as e:
        make_channel(ChannelConfig(name="superpoint"))
    assert str(e.value) == ONNX_HINT and "pip install 'steadyframe[onnx]'" in ONNX_HINT


def test_steadyframe_works_without_torch():
    """A fresh interpreter with no torch: imports, a classic channel, and the
    superpoint channel on its shipped ONNX model (where onnxruntime is installed)."""
    code = ("import sys; sys.modules['torch'] = None\n"
            "import numpy as np, steadyframe, steadyframe.api, steadyframe.cli\n"
            "from steadyframe.features import make_channel, CHANNELS\n"
            "from steadyframe.config import ChannelConfig\n"
            "from steadyframe.types import OptionError\n"
            "g = (np.random.default_rng(0).random((120, 160)) * 255).astype(np.uint8)\n"
            "assert make_channel(ChannelConfig(name='orb')).pair(g, g).src.shape[1] == 2\n"
            "try:\n    c = make_channel(ChannelConfig(name='superpoint')).pair(g, np.roll(g, 3, axis=1))\n"
            "    print(len(c) > 20)\n"
            "except OptionError as e:\n    print(e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        assert r.stdout.strip() == ONNX_HINT
    else:
        assert r.stdout.strip() == "True"


def test_shipped_onnx_model_ships_with_its_threshold():
    from steadyframe.features.superpoint._runtime import THRESHOLD_KEY, OnnxNet

    pytest.importorskip("onnxruntime")
    assert ONNX_WEIGHTS.is_file() and ONNX_WEIGHTS.stat().st_size < 3_000_000   # float16 weights
    net = OnnxNet(ONNX_WEIGHTS)
    # calibrated by train.py (far below SuperPoint's 0.015) and used by the channel
    assert 0 < net.threshold < 0.015 and THRESHOLD_KEY in net.meta
    assert SuperPointChannel().threshold == net.threshold
    heat, desc = net(_photo(96, 64))
    assert heat.shape == (64, 96) and desc.shape == (256, 8, 12)
    assert heat.dtype == desc.dtype == np.float32 and 0 <= heat.min() and heat.max() <= 1


def test_onnx_weights_option(tmp_path):
    pytest.importorskip("onnxruntime")
    mine = tmp_path / "mine.onnx"
    mine.write_bytes(ONNX_WEIGHTS.read_bytes())
    g = _photo()
    a = SuperPointChannel(ChannelConfig(name="superpoint", weights=str(mine))).detect(g)
    b = SuperPointChannel().detect(g)
    assert len(a) > 20 and np.array_equal(a.xy, b.xy) and np.array_equal(a.descriptors, b.descriptors)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(OptionError, match="cannot load superpoint ONNX model") as e:
        SuperPointChannel(ChannelConfig(name="superpoint", weights=str(bad)))
    assert "\n" not in str(e.value)
    with pytest.raises(OptionError, match="not found"):
        SuperPointChannel(ChannelConfig(name="superpoint", weights=str(tmp_path / "nope.onnx")))
    with pytest.raises(OptionError, match="deep_runtime='onnx'"):
        SuperPointChannel(ChannelConfig(name="superpoint", weights=str(mine), deep_runtime="torch"))


# --------------------------------------------------------------------------- network shapes


def test_net_shapes_and_heatmap():
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import (SuperPointNet, heatmap_from_logits,
                                                       sample_descriptors)

    net = SuperPointNet().eval()
    x = torch.rand(2, 1, 64, 96)
    with torch.inference_mode():
        semi, desc = net(x)
        heat = heatmap_from_logits(semi)
        d = sample_descriptors(desc[:1], torch.tensor([[0.0, 0.0], [95.0, 63.0], [40.3, 20.7]]), 96, 64)
    assert semi.shape == (2, 65, 8, 12) and desc.shape == (2, 256, 8, 12)
    assert heat.shape == (2, 64, 96)
    assert float(heat.min()) >= 0 and float(heat.sum(dim=(1, 2)).max()) <= 8 * 12 + 1e-3
    assert d.shape == (3, 256)
    np.testing.assert_allclose(d.norm(dim=1).numpy(), 1.0, atol=1e-5)
    # 4 encoder blocks: 8 convs + 2 per head, MagicLeap's names
    names = {k.split(".")[0] for k in net.state_dict()}
    assert names == {"conv1a", "conv1b", "conv2a", "conv2b", "conv3a", "conv3b", "conv4a", "conv4b",
                     "convPa", "convPb", "convDa", "convDb"}
    assert sum(p.numel() for p in net.parameters()) == 1_300_865


def test_detect_contract():
    ch = _channel(spread="none", border=0)
    g = _photo()
    f = ch.detect(g)
    assert len(f) > 50 and f.binary is False
    assert f.xy.dtype == np.float32 and f.descriptors.dtype == np.float32 and f.descriptors.shape == (len(f), 256)
    np.testing.assert_allclose(np.linalg.norm(f.descriptors, axis=1), 1.0, atol=1e-5)
    assert ch.heatmap(g).shape == (H, W)
    # odd sizes are padded internally; keypoints stay inside the frame
    f2 = ch.detect(_photo(101, 77))
    assert len(f2) and f2.xy[:, 0].max() <= 100 and f2.xy[:, 1].max() <= 76
    assert len(ch.detect(np.full((H, W), 90, np.uint8))) == 0


def test_border_removal():
    b = 20
    f = _channel(spread="none", border=b).detect(_photo())
    assert len(f) > 0
    assert f.xy.min() >= b and f.xy[:, 0].max() <= W - 1 - b and f.xy[:, 1].max() <= H - 1 - b
    assert _channel(spread="none", border=0).detect(_photo()).xy.min() < b


def test_top_k_count_and_order():
    g = _photo()
    all_ = _channel(spread="none").detect(g)
    f = _channel(spread="none", top_k=50).detect(g)
    assert len(all_) > 50 and len(f) == 50
    assert f.scores.min() >= np.sort(all_.scores)[-50] - 1e-7


def test_nms_thins_keypoints():
    g = _photo()
    n0 = len(_channel(spread="none").detect(g))
    n_fixed = len(_channel(spread="none", nms="fixed", nms_radius=4).detect(g))
    n_adapt = len(_channel(spread="none", nms="adaptive", nms_radius=4).detect(g))
    assert n_fixed < n0 and n_adapt < n0


def test_pair_and_hybrid_contract():
    g = _photo(256, 192)
    g2 = np.roll(g, 2, axis=1)
    c = _channel().pair(g, g2)
    assert isinstance(c, Correspondences) and c.n_keypoints > 0
    ch = _channel(hybrid_interval=3)
    assert len(ch.step(g)) == 0 and ch.keyframes == 1
    for i in range(1, 5):
        c = ch.step(np.roll(g, i, axis=1))
        assert len(c) > 0 and c.distance.shape == (len(c),)
    assert ch.keyframes == 2          # frames 0 and 3
    ch.reset()
    assert ch.keyframes == 0 and len(ch.step(g)) == 0


def test_default_is_hybrid_every_fifth_frame_and_zero_runs_the_network_on_every_frame():
    """At its defaults the channel runs the network on a keyframe every 5 frames
    and tracks in between; ``hybrid_interval=0`` matches descriptors on every frame.
    Both recover a known 2 px/frame pan."""
    g = _photo(320, 240, "camera")
    frames = [np.ascontiguousarray(np.roll(g, 2 * i, axis=1)[:, 40:280]) for i in range(11)]
    assert ChannelConfig(name="superpoint").hybrid_interval == 5
    for interval, keyframes in ((None, 3), (0, 0)):    # None: the default; keyframes 0, 5, 10
        kw = {} if interval is None else {"hybrid_interval": interval}
        ch = _channel(deep_threshold=0.0, **kw)
        calls = []
        net = ch._run
        ch._run = lambda x, net=net: calls.append(1) or net(x)
        assert len(ch.step(frames[0])) == 0
        for f in frames[1:]:
            c = ch.step(f)
            assert len(c) > 50
            np.testing.assert_allclose(np.median(c.dst - c.src, axis=0), (2, 0), atol=0.1)
        assert ch.keyframes == keyframes
        assert len(calls) == (keyframes or len(frames))


def test_network_input_width_defaults_to_256_and_deep_width_overrides_it():
    """deep_width 0: frames wider than 256 px reach the network at 256 px (keypoints
    mapped back to the frame); a deep_width at least the frame's runs it on the whole frame."""
    g = _photo(480, 360, "camera")
    for width, seen in ((0, (256, 192)), (480, (480, 360)), (320, (320, 240))):
        ch = _channel(deep_threshold=0.0, hybrid_interval=0, deep_width=width)
        shapes = []
        net = ch._run
        ch._run = lambda x, net=net: shapes.append(x.shape) or net(x)
        f = ch.detect(g)
        assert shapes == [(seen[1], seen[0])]
        assert len(f) > 50 and f.xy[:, 0].max() > 400 and f.xy[:, 1].max() > 300  # frame pixels


def test_magicleap_layout_loads(tmp_path):
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import SuperPointNet, load_weights

    torch.manual_seed(1)
    ref = SuperPointNet()
    keys = ["conv1a", "conv1b", "conv2a", "conv2b", "conv3a", "conv3b", "conv4a", "conv4b",
            "convPa", "convPb", "convDa", "convDb"]
    shapes = {"conv1a": (64, 1), "conv1b": (64, 64), "conv2a": (64, 64), "conv2b": (64, 64),
              "conv3a": (128, 64), "conv3b": (128, 128), "conv4a": (128, 128), "conv4b": (128, 128),
              "convPa": (256, 128), "convPb": (65, 256), "convDa": (256, 128), "convDb": (256, 256)}
    state = {}
    for k in keys:  # built by hand with MagicLeap's key names and shapes
        co, ci = shapes[k]
        ks = 1 if k in ("convPb", "convDb") else 3
        state[f"{k}.weight"] = torch.randn(co, ci, ks, ks) * 0.05
        state[f"{k}.bias"] = torch.randn(co) * 0.01
    path = tmp_path / "superpoint_v1.pth"
    torch.save(state, path)
    net = load_weights(SuperPointNet(), path)
    for k, v in state.items():
        assert torch.equal(net.state_dict()[k], v)
    # DataParallel prefix and fp16 are accepted
    p16 = tmp_path / "dp16.pth"
    torch.save({"module." + k: v.half() for k, v in state.items()}, p16)
    net16 = load_weights(SuperPointNet(), p16)
    assert net16.conv1a.weight.dtype == torch.float32
    # the channel takes weights=PATH, on PyTorch and (exported on the fly) on onnxruntime
    ch = SuperPointChannel(ChannelConfig(name="superpoint", weights=str(path), deep_runtime="torch"), device="cpu")
    assert torch.equal(ch.net.convDb.weight, state["convDb.weight"])
    if importlib.util.find_spec("onnxruntime"):
        on_ort = SuperPointChannel(ChannelConfig(name="superpoint", weights=str(path)))
        assert on_ort.net is None
        np.testing.assert_allclose(on_ort.heatmap(_photo()), ch.heatmap(_photo()), atol=1e-5)
    bad = tmp_path / "bad.pth"
    torch.save({"conv1.weight": torch.zeros(1)}, bad)
    with pytest.raises(OptionError, match="cannot load superpoint weights"):
        SuperPointChannel(ChannelConfig(name="superpoint", weights=str(bad)), device="cpu")
    with pytest.raises(OptionError, match="not found"):
        SuperPointChannel(ChannelConfig(name="superpoint", weights=str(tmp_path / "nope.pth")))
    del ref


def test_config_fields_validated():
    with pytest.raises(OptionError):
        ChannelConfig(name="superpoint", hybrid_interval=-1)
    with pytest.raises(OptionError):
        ChannelConfig(name="superpoint", deep_threshold=-0.1)
    with pytest.raises(OptionError):
        ChannelConfig(name="superpoint", deep_threshold=1.0)
    with pytest.raises(OptionError):
        ChannelConfig(name="superpoint", deep_width=5)


# --------------------------------------------------------------------------- shipped weights

#: Known sub-pixel shift of a held-out photograph (camera, 480x360).
SHIFT = (3.4, -2.7)


def _shift_error(cfg):
    g = _photo(480, 360, "camera")
    m = np.float64([[1, 0, SHIFT[0]], [0, 1, SHIFT[1]]])
    g2 = cv2.warpAffine(g, m, (480, 360), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)
    ch = make_channel(cfg)
    c = ch.pair(g, g2)
    assert len(c) >= 20, f"only {len(c)} matches"
    a, inl = cv2.estimateAffinePartial2D(c.src, c.dst, method=cv2.RANSAC, ransacReprojThreshold=1.0)
    d = c.dst[inl.ravel() == 1] - c.src[inl.ravel() == 1]
    est = np.median(d, axis=0)
    return float(np.hypot(est[0] - SHIFT[0], est[1] - SHIFT[1]))


@pytest.mark.parametrize("runtime", ["onnx", "torch"])
def test_shipped_weights_recover_shift(runtime):
    pytest.importorskip("onnxruntime" if runtime == "onnx" else "torch")
    err = _shift_error(ChannelConfig(name="superpoint", nms="fixed", deep_runtime=runtime))
    assert err <= 0.2, f"shift error {err:.3f} px"


def test_hybrid_on_the_shipped_model_tracks_a_known_pan():
    """Hybrid mode: keyframes every 3 frames, KLT in between, each step's motion the pan's."""
    g = _photo(320, 240, "camera")
    ch = _channel(hybrid_interval=3, deep_threshold=0.0)
    frames = [np.ascontiguousarray(np.roll(g, 2 * i, axis=1)[:, 40:280]) for i in range(7)]
    assert len(ch.step(frames[0])) == 0
    for f in frames[1:]:
        c = ch.step(f)
        assert len(c) > 50 and c.n_keypoints > 50
        np.testing.assert_allclose(np.median(c.dst - c.src, axis=0), (2, 0), atol=0.05)
    assert ch.keyframes == 3          # frames 0, 3 and 6


def test_random_net_onnx_export_matches_torch():
    """A network exported on the fly and run by onnxruntime gives PyTorch's outputs and keypoints."""
    pytest.importorskip("onnxruntime")
    g = _photo(200, 152)
    ta, tb = _random_channel(), _random_channel(deep_runtime="onnx")
    assert ta.net is not None and tb.net is None
    ha, da, *_ = ta._forward(g)
    hb, db, *_ = tb._forward(g)
    assert ha.shape == hb.shape == (152, 200) and da.shape == db.shape == (256, 19, 25)
    np.testing.assert_allclose(ha, hb, atol=1e-5)
    np.testing.assert_allclose(da, db, atol=1e-4)
    # the random net's scores tie often: compare the keypoint sets, not their order
    a, b = ta.detect(g), tb.detect(g)
    pa, pb = {tuple(np.round(p, 2)) for p in a.xy}, {tuple(np.round(p, 2)) for p in b.xy}
    assert len(a) > 20 and len(pa & pb) >= 0.95 * len(pa)


def test_descriptor_sampling_matches_torch_grid_sample():
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import sample_descriptors as torch_sample
    from steadyframe.features.superpoint._runtime import sample_descriptors

    rng = np.random.default_rng(0)
    desc = rng.normal(size=(256, 6, 9)).astype(np.float32)
    # inside, on cell centres, and beyond the outer centres (border clamp)
    xy = np.r_[rng.uniform(0, 72, (200, 2)) * [1, 48 / 72], [[3.5, 3.5], [0, 0], [71, 47], [-0.5, 20]]]
    xy = xy.astype(np.float32)
    ref = torch_sample(torch.from_numpy(desc)[None], torch.from_numpy(xy), 72, 48).numpy()
    got = sample_descriptors(desc, xy)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert sample_descriptors(desc, xy[:0]).shape == (0, 256)


def test_shipped_onnx_model_is_the_shipped_weights(tmp_path):
    """The shipped ONNX model computes what the shipped PyTorch weights compute, carries
    their threshold, and the channel finds the same keypoints and matches on both runtimes;
    the export script rebuilds it."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from steadyframe.features.superpoint import export_onnx
    from steadyframe.features.superpoint._net import weights_meta
    from steadyframe.features.superpoint._runtime import OnnxNet, TorchNet

    net, meta = export_onnx.load_torch_net(DEFAULT_WEIGHTS)
    shipped = OnnxNet(ONNX_WEIGHTS)
    assert shipped.threshold == pytest.approx(weights_meta(DEFAULT_WEIGHTS)["deep_threshold"], rel=1e-12)
    g = _photo(240, 176)
    for a, b, tol in zip(TorchNet(torch, net)(g), shipped(g), (1e-5, 1e-4)):
        np.testing.assert_allclose(a, b, atol=tol)
    # the channel on both runtimes: same keypoints, same matches
    g1 = _photo(480, 360)
    g2 = cv2.warpAffine(g1, np.float64([[1, 0, SHIFT[0]], [0, 1, SHIFT[1]]]), (480, 360),
                        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT101)
    on = {rt: SuperPointChannel(ChannelConfig(name="superpoint", deep_runtime=rt), device="cpu")
          for rt in ("onnx", "torch")}
    fa, fb = on["onnx"].detect(g1), on["torch"].detect(g1)
    assert len(fa) == len(fb) > 100
    np.testing.assert_allclose(fa.xy, fb.xy, atol=1e-3)
    np.testing.assert_allclose(fa.descriptors, fb.descriptors, atol=1e-4)
    ca, cb = on["onnx"].pair(g1, g2), on["torch"].pair(g1, g2)
    assert abs(len(ca) - len(cb)) <= 0.02 * len(cb) and len(cb) > 100
    common = {tuple(np.round(p, 2)) for p in ca.src} & {tuple(np.round(p, 2)) for p in cb.src}
    assert len(common) >= 0.98 * len(cb)
    # the export script writes an equivalent model
    out = tmp_path / "again.onnx"
    assert export_onnx.main(["--out", str(out)]) == 0
    again = OnnxNet(out)
    assert again.meta == shipped.meta
    for a, b in zip(again(g), shipped(g)):
        np.testing.assert_array_equal(a, b)


def test_threshold_comes_from_config_then_weights_then_default(tmp_path):
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import META_KEY, SuperPointNet

    state = SuperPointNet().state_dict()
    plain, tagged = tmp_path / "plain.pt", tmp_path / "tagged.pt"
    torch.save(state, plain)
    torch.save({"state_dict": state, META_KEY: {"deep_threshold": 0.0042}}, tagged)
    ch = lambda w, **kw: SuperPointChannel(ChannelConfig(name="superpoint", weights=str(w), **kw), device="cpu")  # noqa: E731
    assert ch(plain).threshold == pytest.approx(0.015)
    assert ch(tagged).threshold == pytest.approx(0.0042)
    assert ch(tagged, deep_threshold=0.05).threshold == pytest.approx(0.05)


def test_calibrated_threshold_fires_as_often_as_asked():
    torch = pytest.importorskip("torch")
    from steadyframe.features.superpoint._net import SuperPointNet, heatmap_from_logits
    from steadyframe.features.superpoint.train import _tensor, calibrate_threshold

    torch.manual_seed(1)
    net = SuperPointNet().eval()
    crops = [_photo(160, 120, n) for n in ("camera", "coins", "brick", "moon")]
    t = calibrate_threshold(torch, net, crops, 40.0)
    counts = []
    with torch.inference_mode():
        for c in crops:
            heat = heatmap_from_logits(net(_tensor(torch, [c]))[0])[0].numpy()
            peak = (heat >= cv2.dilate(heat, np.ones((3, 3), np.uint8))) & (heat >= t)
            peak[:4] = peak[-4:] = False
            peak[:, :4] = peak[:, -4:] = False
            counts.append(int(peak.sum()))
    assert abs(np.mean(counts) - 40.0) <= 1.0, counts


def test_soft_cell_targets_put_mass_where_the_teacher_scores():
    from steadyframe.features.superpoint._teacher import soft_cell_targets

    score = np.zeros((16, 24), np.float32)
    score[3, 13] = 0.9          # cell (0, 1), pixel (3, 5) -> channel 3 * 8 + 5
    score[10, 2] = 0.3          # cell (1, 0), pixel (2, 2) -> channel 18
    t = soft_cell_targets(score)
    assert t.shape == (65, 2, 3)
    np.testing.assert_allclose(t.sum(0), 1.0, atol=1e-6)
    assert t[29, 0, 1] == pytest.approx(0.9, abs=1e-3) and t[64, 0, 1] == pytest.approx(0.1, abs=1e-6)
    assert t[18, 1, 0] == pytest.approx(0.3, abs=1e-3) and t[64, 1, 0] == pytest.approx(0.7, abs=1e-6)
    assert t[64, 0, 0] == pytest.approx(1.0)    # an empty cell is all dustbin


def test_export_script_errors_are_one_line(monkeypatch, tmp_path, capsys):
    from steadyframe.features.superpoint import export_onnx

    if importlib.util.find_spec("torch"):
        assert export_onnx.main(["--weights", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "x.onnx")]) == 2
        assert capsys.readouterr().err.strip() == f"error: superpoint weights not found: {tmp_path / 'nope.pt'}"
    _block(monkeypatch, "torch")
    assert export_onnx.main(["--out", str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'steadyframe[deep]'" in err
    assert not (tmp_path / "x.onnx").exists()
