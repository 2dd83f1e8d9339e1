"""``steadyframe train superpoint``: bad input gives one-line errors; a tiny run writes
weights the channel loads (skipped without torch)."""

import importlib.util
import subprocess
import sys

import cv2
import numpy as np
import pytest


def run(*args):
    return subprocess.run([sys.executable, "-m", "steadyframe", "train", "superpoint", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def one_line_error(p):
    assert p.returncode != 0
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("steadyframe: error: "), p.stderr
    return lines[0]


def test_needs_exactly_one_source(tmp_path):
    assert "exactly one of" in one_line_error(run("--out", tmp_path / "w.pt"))
    assert "exactly one of" in one_line_error(run("--images", tmp_path, "--video", tmp_path / "v.mp4",
                                                  "--out", tmp_path / "w.pt"))


def test_missing_source_and_bad_numbers(tmp_path):
    assert "no such folder" in one_line_error(run("--images", tmp_path / "nope", "--out", tmp_path / "w.pt"))
    assert "no such file" in one_line_error(run("--video", tmp_path / "nope.mp4", "--out", tmp_path / "w.pt"))
    assert ">= 1" in one_line_error(run("--images", tmp_path, "--steps", "0", "--out", tmp_path / "w.pt"))
    assert "does not exist" in one_line_error(run("--images", tmp_path, "--out", tmp_path / "no" / "w.pt"))


def test_tiny_run_writes_loadable_weights(tmp_path):
    torch = pytest.importorskip("torch")
    from steadyframe.bench.photos import load_photo
    from steadyframe.config import ChannelConfig
    from steadyframe.features.superpoint import SuperPointChannel
    from steadyframe.features.superpoint._net import SuperPointNet

    torch.manual_seed(0)
    init = tmp_path / "init.pt"
    torch.save(SuperPointNet().state_dict(), init)
    imgs = tmp_path / "imgs"
    imgs.mkdir()
    for i, name in enumerate(("camera", "coins", "brick")):
        cv2.imwrite(str(imgs / f"f{i}.png"), cv2.resize(load_photo(name), (200, 150)))
    out = tmp_path / "mine.pt"
    p = run("--images", imgs, "--out", out, "--init", init, "--steps", "2", "--batch", "2",
            "--adapt-images", "2", "--threads", "1")
    assert p.returncode == 0, p.stderr
    assert out.is_file() and out.with_suffix(".json").is_file()
    ch = SuperPointChannel(ChannelConfig(name="superpoint", weights=str(out), deep_runtime="torch"), device="cpu")
    before = torch.load(init, weights_only=True)
    after = ch.net.state_dict()
    # trained: the weights moved from where they started
    assert any(not torch.allclose(before[k].float(), after[k].float()) for k in before)
    g = (np.random.default_rng(0).random((120, 160)) * 255).astype(np.uint8)
    assert ch.detect(g).descriptors.shape[1] == 256
    # the default runtime runs them too (exported to ONNX on the fly)
    if importlib.util.find_spec("onnxruntime"):
        on_ort = SuperPointChannel(ChannelConfig(name="superpoint", weights=str(out)))
        np.testing.assert_allclose(on_ort.heatmap(g), ch.heatmap(g), atol=1e-5)
